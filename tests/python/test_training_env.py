"""The training package's pins (models/): pyproject.toml's dependencies, requirements.txt and
the lock agree, and the lock pins every package exactly (no torch install is needed to check)."""

import re
import tomllib
from pathlib import Path

MODELS = Path(__file__).resolve().parents[2] / "models"


def pins(path):
    out = {}
    for line in path.read_text().splitlines():
        line = line.split("#")[0].strip()
        if not line:
            continue
        m = re.fullmatch(r"([A-Za-z0-9_.\-]+)==([^\s;]+)", line)
        assert m, f"{path.name}: `{line}` is not pinned with =="
        out[m.group(1).lower().replace("_", "-")] = m.group(2)
    return out


def test_pyproject_requirements_and_lock_agree():
    project = tomllib.loads((MODELS / "pyproject.toml").read_text())["project"]
    direct = {}
    for d in project["dependencies"] + project["optional-dependencies"]["test"]:
        name, version = d.split("==")
        direct[name.lower()] = version
    assert direct == pins(MODELS / "requirements.txt")
    lock = pins(MODELS / "requirements.lock")
    for name, version in direct.items():
        assert lock.get(name) == version, f"{name}: lock {lock.get(name)}, pyproject {version}"
    assert "torch" in lock and len(lock) > len(direct)
