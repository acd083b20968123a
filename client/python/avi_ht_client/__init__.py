"""Receive AVI-HT hand poses from avi-htd (docs/ipc.md) over iceoryx2 shared memory.

    from avi_ht_client import Landmark, PoseSubscriber, joint_locations
    with PoseSubscriber("right") as poses:
        newest = poses.latest()          # (pose, skipped) or None: a render loop's call
        pose = poses.wait(0.1)           # the oldest unread pose, or None after 100 ms
        if pose is not None:
            print(pose.sequence, list(pose.landmarks_mm[Landmark.INDEX_TIP]))
            print(pose.landmarks()[Landmark.WRIST])     # numpy views: landmarks(), angles(), sigmas()
            xr = openxr_joints(pose)                   # OpenXR's 26 joints: numpy, metres, flags

    predictor = Predictor()                      # the joints at a display time (docs/openxr.md)
    predictor.push(pose); predictor.predict(display_time_ns)

From a shell: `avi-ht-watch right --prefix headset --count 100`.
"""

from .names import DOF_NAMES, LANDMARK_NAMES, XR_JOINT_NAMES, Dof, Landmark, XrJoint
from .openxr import JointLocation, JointVelocity, OpenXrJoints, joint_locations, joint_velocities, openxr_joints
from .predict import DEFAULT_HORIZON_NS, OneEuro, Prediction, Predictor
from .pose import (
    FUSION_MODES,
    HANDS,
    LAYOUT_VERSION,
    NUM_DOFS,
    NUM_LANDMARKS,
    NUM_SENSORS,
    NUM_XR_JOINTS,
    POSE_SOURCES,
    HandPose,
    Status,
)
from .subscriber import (
    DEFAULT_PREFIX,
    DomainError,
    LayoutError,
    PoseSubscriber,
    domain_config,
    domain_dir,
    pose_service_name,
)

__version__ = "0.1.0"
