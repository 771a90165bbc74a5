"""report.json's placements (app/report.py): the estimate, what checked it, the truth, warnings."""

import math

from anticipate.app.report import REPORT_KEYS, build_report
from anticipate.app.runner import RunResult
from anticipate.scene import ObjectClass, Slot

SLOT = Slot("slot_t3", ObjectClass.TABLE, 10.2, 2.1, math.pi / 2)


def test_a_placement_shows_the_estimate_what_checked_it_the_truth_and_its_warnings():
    record = {"id": "slot_t3", "object": "table_1", "class": "table", "trans_error_m": 0.018,
              "yaw_error_deg": 0.2, "time": 246.45, "estimate": [10.218, 2.1, math.pi / 2],
              "checked_by": "sensor network",
              "warnings": ["Open grippers: open: gripper_timeout with nothing held (fingers still moving)"]}
    result = RunResult("success", None, 100, 250.0, 60.0, placements=[record])
    report = build_report(result, slots=[SLOT], ground_truth={"table_1": (10.22, 2.1, math.pi / 2)})
    assert set(REPORT_KEYS) <= set(report)
    placed = report["placements"][0]
    assert placed["trans_error_m"] == 0.02 and placed["true_pose"] == [10.22, 2.1, 1.5708]
    assert placed["estimated_trans_error_m"] == 0.018 and placed["estimated_pose"] == [10.218, 2.1, 1.5708]
    assert placed["checked_by"] == "sensor network"
    assert report["warnings"] == ["slot_t3: " + record["warnings"][0]]
    assert report["status"] == "success" and report["failure"] is None


def test_without_ground_truth_the_truth_is_null_and_an_old_record_reads_as_unchecked():
    record = {"id": "slot_t3", "object": "table_1", "class": "table", "trans_error_m": float("nan"),
              "yaw_error_deg": float("nan"), "time": 3.0}
    report = build_report(RunResult("success", None, 1, 3.0, 1.0, placements=[record]), slots=[SLOT])
    placed = report["placements"][0]
    assert placed["trans_error_m"] is None and placed["true_pose"] is None
    assert placed["estimated_trans_error_m"] is None and placed["estimated_pose"] is None
    assert placed["checked_by"] is None and placed["warnings"] == [] and report["warnings"] == []
