"""The training code reads the constants it shares with Rust from one committed file
(models/avi_ht/shared_constants.json, written from the Rust definitions and held to them by
core/tests/shared_constants.rs), never as re-typed numbers."""

import importlib.util
import json
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PACKAGE = REPO / "models" / "avi_ht"
SHARED = json.loads((PACKAGE / "shared_constants.json").read_text())


def load_constants():
    spec = importlib.util.spec_from_file_location("avi_ht_constants", PACKAGE / "constants.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_constants_module_exposes_the_shared_file():
    c = load_constants()
    assert c.NUM_DOFS == SHARED["num_dofs"] == 22
    assert c.NUM_LANDMARKS == SHARED["num_landmarks"]
    assert c.NUM_SENSORS == SHARED["num_sensors"]
    assert c.CROP_SIZE == SHARED["crop_size"]
    assert c.PLACEHOLDER_INTRINSICS == SHARED["placeholder_intrinsics"]
    assert c.DOF_NAMES == SHARED["dof_names"] and len(c.DOF_NAMES) == c.NUM_DOFS
    assert c.CONTRACT_VERSION == SHARED["contract_version"]


def test_no_module_retypes_a_shared_constant():
    names = ["NUM_DOFS", "NUM_LANDMARKS", "NUM_FRAMES", "NUM_SENSORS", "IMU_SENSORS", "CROP_SIZE",
             "PLACEHOLDER_INTRINSICS", "CONTRACT_VERSION", "DOF_NAMES", "WRIST_LANDMARK", "FINGERTIPS", "NONE"]
    assignment = re.compile(r"^(%s)\s*(:[^=]*)?=(?!\s*_SHARED)" % "|".join(names), re.M)
    offenders = []
    for path in sorted(PACKAGE.glob("*.py")):
        for m in assignment.finditer(path.read_text()):
            offenders.append(f"{path.name}: {m.group(0).strip()}")
    assert not offenders, f"re-typed shared constants (import them from avi_ht.constants): {offenders}"
