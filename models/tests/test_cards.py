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
    while fused.get("fine_tuned_from"):  # a fine-tuned model: where its first training started
        fused = fused["fine_tuned_from"]
    # The pipeline's own control starts where the fused model's vision weights came from (models/train
    # records the resolved runs directory).
    assert cards.control_provenance({"init_from": [fused["init_from"][-1]]}) == [], "the pipeline's own control"
    other = cards.control_provenance({"init_from": ["../out/elsewhere/runs/vision/best.pt"]})
    assert len(other) == 1 and "in distribution, not pairwise" in other[0] and "../out/elsewhere" in other[0]


def test_a_fine_tuned_models_card_says_how_it_was_first_trained_and_then_fine_tuned(tmp_path, monkeypatch):
    shutil.copytree(cards.MODELS_DIR / "reference", tmp_path / "reference")
    info = json.loads((tmp_path / "reference" / "avi_ht_ume.json").read_text())
    first = info["training"]["config"]
    while first.get("fine_tuned_from"):
        first = first["fine_tuned_from"]
    info["training"]["config"] = dict(first, epochs=5, lr=2e-4, decay_epoch=4, crop_recipe="loop",
                                      init_from=["runs/onnx/avi_ht_ume.pt"], fine_tuned_from=first)
    (tmp_path / "reference" / "avi_ht_ume.json").write_text(json.dumps(info))
    monkeypatch.setattr(cards, "MODELS_DIR", tmp_path)
    cards.write_cards(tmp_path / "no-runs", None)
    card = (tmp_path / "avi_ht_ume.md").read_text()
    assert f"| epochs | {first['epochs']} (Adam lr {first['lr']}" in card
    assert "| fine-tuned | `models/train --fine-tune --crop-recipe loop`" in card and "trained 5 more epochs (lr 0.0002" in card
    assert f"recipe `{first.get('crop_recipe', 'shard')}`, then `loop`" in card
    # Where it first started from, not the rebuilt checkpoint.
    assert "onnx/avi_ht_ume.pt" not in card.split("| initialised from |")[1].splitlines()[0]
