"""The models' exported file names (models/<name>.onnx), shared by training, export and evaluation."""

# Exported file name of each model kind.
NAMES = {"vision": "umetrack_vision", "fused": "avi_ht_ume", "imu": "imu_tracker"}
# The vision-only model trained as long as the fused one (models/README.md).
CONTROL_NAME = "umetrack_vision_control"
