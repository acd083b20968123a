"""split_errors' occlusion-target line: the fused model's reductions against vision-only."""

from avi_ht.split_errors import occlusion_gains


def row(mkpe, f_mkpe):
    return {"MKPE": mkpe, "F.MKPE": f_mkpe}


def test_reductions_and_verdict():
    vision = {"all": row(10.0, 20.0), "heavily occluded": row(20.0, 20.0)}
    fused = {"all": row(8.0, 10.0), "heavily occluded": row(12.0, 15.0)}
    line = occlusion_gains(vision, fused)
    assert line == ("MKPE reduction 20.00% all, 40.00% heavily occluded (larger there); "
                    "F.MKPE reduction 50.00% all, 25.00% heavily occluded (not larger there)")
