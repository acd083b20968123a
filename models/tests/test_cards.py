"""The cards regenerate from a clone that has no training runs without losing their training rows."""

import json
import shutil

from avi_ht import cards


def test_cards_regenerate_unchanged_without_the_runs(tmp_path, monkeypatch):
    shutil.copytree(cards.MODELS_DIR / "reference", tmp_path / "reference")
    committed = {}
    for name in cards.DESCRIPTIONS:
        committed[name] = (cards.MODELS_DIR / f"{name}.md").read_text()
        (tmp_path / f"{name}.md").write_text(committed[name])
    results = json.loads((cards.MODELS_DIR / "eval" / "results.json").read_text())
    monkeypatch.setattr(cards, "MODELS_DIR", tmp_path)
    cards.write_cards(tmp_path / "no-runs", results)
    for name, text in committed.items():
        card = (tmp_path / f"{name}.md").read_text()
        assert "| training wall time |" in card and "| best validation |" in card, name
        assert card == text, name


def test_the_control_card_says_when_it_did_not_start_where_the_fused_model_did():
    fused = json.loads((cards.MODELS_DIR / "reference" / "avi_ht_ume.json").read_text())["training"]["config"]
    # The pipeline's own control starts where the fused model's vision weights came from (models/train
    # records the resolved runs directory).
    assert cards.control_provenance({"init_from": [fused["init_from"][-1]]}) == [], "the pipeline's own control"
    other = cards.control_provenance({"init_from": ["../out/elsewhere/runs/vision/best.pt"]})
    assert len(other) == 1 and "in distribution, not pairwise" in other[0] and "../out/elsewhere" in other[0]
