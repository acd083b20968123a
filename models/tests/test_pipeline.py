"""models/train: the trainer's crop recipes, and the dataset it trains on."""

import json

import pytest

from avi_ht.pipeline import CROP_RECIPE_NAMES, ensure_dataset
from avi_ht.train import CROP_RECIPES


def test_pipeline_offers_the_trainers_crop_recipes():
    assert CROP_RECIPE_NAMES == list(CROP_RECIPES)


def test_a_dataset_made_without_the_asked_distal_flexion_is_refused(tmp_path):
    (tmp_path / "manifest.json").write_text(json.dumps({"distal_flex_rad": 0.0}))
    with pytest.raises(SystemExit, match=r"--distal-flex 0.5: .* was made with distal_flex_rad 0.0"):
        ensure_dataset(tmp_path, 0.5)
    ensure_dataset(tmp_path, 0.0)  # the same: nothing to make, nothing to refuse
    ensure_dataset(tmp_path)  # not asked: any dataset there is used
