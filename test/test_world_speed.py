"""The world speed benchmark runs and reports consistent numbers."""
import pytest

from dpo_ros.bench.world_speed import measure_world_speed


def test_measure_world_speed_reports_both_rates_and_their_ratio():
    report = measure_world_speed(50)
    assert report["steps"] == 50 and report["frame_skip"] == 10
    assert report["world_steps_per_s"] > 0 and report["bare_steps_per_s"] > 0
    ratio = report["bare_steps_per_s"] / report["world_steps_per_s"]
    assert report["overhead_ratio"] == pytest.approx(ratio)


def test_measure_world_speed_rejects_no_steps():
    with pytest.raises(ValueError, match="steps"):
        measure_world_speed(0)
