"""A model whose outputs break the contract's ranges (docs/model-contract.md, "Checks the tracker
makes on every output") through the real daemon: the committed vision model with its
`hand_present` multiplied by 7 (a probability of 7) is never published as a hand; the daemon
counts every such output (`out_of_range_outputs`). An issue-25 finding: such a value was
published as is."""

import json
import os
import subprocess
from pathlib import Path

from daemon_helpers import receive_until_exit
import onnx
from onnx import helper, numpy_helper
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("AVI_HT_BIN", str(ROOT / "target" / "release" / "avi-ht")))
DAEMON = BIN.parent / "avi-htd"
from avi_ht_client import PoseSubscriber, Status  # noqa: E402


def broken_model(path: Path) -> None:
    model = onnx.load(str(ROOT / "models" / "umetrack_vision.onnx"))
    graph = model.graph
    for node in graph.node:
        node.output[:] = ["hand_present_raw" if o == "hand_present" else o for o in node.output]
    seven = numpy_helper.from_array(np.array([7.0], dtype=np.float32), name="seven")
    graph.initializer.append(seven)
    graph.node.append(helper.make_node("Mul", ["hand_present_raw", "seven"], ["hand_present"]))
    onnx.checker.check_model(model)
    onnx.save(model, str(path))


def test_a_presence_of_seven_is_never_published_as_a_hand(tmp_path):
    recording = tmp_path / "session.mcap"
    subprocess.run(
        [str(BIN), "sim", "--activity", "pouring_from_bottle", "--subject", "5", "--duration", "2",
         "--hand", "right", "-o", str(recording)],
        check=True, stdout=subprocess.DEVNULL)
    model = tmp_path / "presence_seven.onnx"
    broken_model(model)
    config = tmp_path / "avi-htd.toml"
    config.write_text(
        'hand = "right"\nmode = "vision"\n'
        f'[source]\nkind = "replay"\nrecording = "{recording}"\npace = "fast"\n'
        f'[inference]\nvision_model = "{model}"\n')
    report_path = tmp_path / "report.json"
    prefix = f"pyrange{os.getpid()}"
    with PoseSubscriber("right", prefix) as poses:
        daemon = subprocess.Popen(
            [str(DAEMON), "--config", str(config), "--service-prefix", prefix, "--report", str(report_path)],
            env={**os.environ, "RUST_LOG": "error"}, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        received = receive_until_exit(poses, daemon)
        _, stderr = daemon.communicate(timeout=10)
    assert daemon.returncode == 0, stderr.decode()
    fusion = json.loads(report_path.read_text())["fusion"]
    # Fast pace (without a detector each frame searches 18 priors): every frame tracked; the
    # subscriber may miss poses past its 8-pose buffer, not the check.
    assert fusion["published"] == fusion["frames"] > 100 and len(received) > 20, fusion
    # Every frame's model output was refused (each re-acquisition candidate too), none used.
    assert fusion["out_of_range_outputs"] >= fusion["frames"], fusion
    assert fusion["non_finite_outputs"] == 0
    assert not any(p.status & Status.HAND_PRESENT for p in received)
    assert all(0.0 <= p.hand_present <= 1.0 for p in received)
