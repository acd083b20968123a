"""models/train offers exactly the trainer's crop recipes."""

from avi_ht.pipeline import CROP_RECIPE_NAMES
from avi_ht.train import CROP_RECIPES


def test_pipeline_offers_the_trainers_crop_recipes():
    assert CROP_RECIPE_NAMES == list(CROP_RECIPES)
