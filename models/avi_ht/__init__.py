"""AVI-HT training, export and evaluation (PyTorch). See models/README.md."""
