"""Issue 3's targets as models/evaluate judges them (evaluate.issue_targets), on hand-made tables."""

from avi_ht.evaluate import CONTROL_ROW, ROWS, issue_targets, targets_markdown


def tables():
    def row(mkpe, fmkpe, mkpe_t):
        return {"MKPE": mkpe, "F.MKPE": fmkpe, "MKPE.T": mkpe_t}
    all_frames = {ROWS[0]: row(10.0, 20.0, 4.0), ROWS[1]: row(9.0, 18.0, 3.0), ROWS[2]: row(None, None, 2.0),
                  ROWS[3]: row(7.5, 14.0, 2.0), CONTROL_ROW: row(8.0, 16.0, 3.5)}
    heavy = {ROWS[0]: row(12.0, 24.0, 5.0), ROWS[1]: row(11.0, 22.0, 3.0), ROWS[2]: row(None, None, 2.0),
             ROWS[3]: row(8.4, 18.0, 2.0), CONTROL_ROW: row(9.0, 19.0, 4.0)}
    return all_frames, heavy


def by_name(targets):
    return {t["target"]: t for t in targets}


def test_the_targets_follow_the_baseline():
    all_frames, heavy = tables()
    vision = by_name(issue_targets(all_frames, heavy, ROWS[0]))
    control = by_name(issue_targets(all_frames, heavy, CONTROL_ROW))
    mkpe, fmkpe = "MKPE at least 20% below vision-only", "F.MKPE at least 25% below vision-only"
    # 10 -> 7.5 is 25% (met); 8 -> 7.5 is 6.25% (missed).
    assert vision[mkpe] == {"target": mkpe, "value": "25.0%", "met": True}
    assert control[mkpe]["value"] == "6.2%" and not control[mkpe]["met"]
    # 20 -> 14 is 30% (met); 16 -> 14 is 12.5% (missed).
    assert vision[fmkpe]["met"] and not control[fmkpe]["met"]
    occluded = "larger MKPE reduction on the heavily occluded frames than on all"
    # Occluded: 12 -> 8.4 is 30% > 25% (met); 9 -> 8.4 is 6.7% > 6.25% (met).
    assert vision[occluded]["met"] and control[occluded]["met"]
    assert vision[occluded]["value"] == "30.0% vs 25.0%"
    f_occluded = "larger F.MKPE reduction on the heavily occluded frames than on all"
    # 24 -> 18 is 25% < 30% (missed); 19 -> 18 is 5.3% < 12.5% (missed).
    assert not vision[f_occluded]["met"] and not control[f_occluded]["met"]


def test_mkpe_t_and_ekf_targets_do_not_depend_on_the_baseline():
    all_frames, heavy = tables()
    for baseline in (ROWS[0], CONTROL_ROW):
        t = by_name(issue_targets(all_frames, heavy, baseline))
        assert t["AVI-HT-UME MKPE.T at or below IMU-only's"]["met"], "2.0 equals IMU-only's 2.0"
        assert t["EKF better than vision-only on MKPE.T (the EKF's own input)"]["met"]
    all_frames[ROWS[3]]["MKPE.T"] = 2.01
    all_frames[ROWS[1]]["MKPE.T"] = 4.0
    t = by_name(issue_targets(all_frames, heavy, CONTROL_ROW))
    assert not t["AVI-HT-UME MKPE.T at or below IMU-only's"]["met"]
    assert not t["EKF better than vision-only on MKPE.T (the EKF's own input)"]["met"], "equal is not better"


def test_the_table_has_a_column_per_baseline():
    all_frames, heavy = tables()
    lines = targets_markdown({name: issue_targets(all_frames, heavy, name) for name in (ROWS[0], CONTROL_ROW)})
    assert lines[0] == f"| target | against {ROWS[0]} | against {CONTROL_ROW} |"
    assert lines[1] == "|---|---|---|"
    assert lines[2] == "| MKPE at least 20% below vision-only | 25.0%, met | 6.2%, MISSED |"
    assert len(lines) == 2 + 6
