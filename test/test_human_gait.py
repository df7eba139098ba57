"""The human-gait comparison reads the walker's figures from the run's own signals."""
import numpy as np
import pytest

from humanoid_gait.analysis.human_gait import NORMAL_ADULT_WALKING, comparison_rows, walker_figures


def test_the_walkers_figures_come_from_its_signals(cfg):
    from humanoid_gait.sim import Simulation
    rec = Simulation(cfg).run(cycles=2)
    fig = walker_figures(rec.rows, 56.0, 9.81, 1.60)
    assert fig["double_support_fraction"] == pytest.approx(np.isin(rec["phase"], (0, 2)).mean())
    knee = np.degrees(0.5 * (np.ptp(rec["q"][:, 4]) + np.ptp(rec["q"][:, 5])))
    assert fig["knee_range_deg"] == pytest.approx(knee)
    fz = rec["ground"][:, :, 2][rec["ground"][:, :, 9] > 0]
    assert fig["vertical_grf_peak_bw"] == pytest.approx(fz.max() / (56.0 * 9.81))
    assert 0.5 < fig["vertical_grf_midstance_bw"] < fig["vertical_grf_peak_bw"]
    assert set(NORMAL_ADULT_WALKING) <= set(fig)


def test_each_figure_is_placed_against_its_normal_range():
    rows = {r[0]: r[3] for r in comparison_rows({"speed_m_s": 0.4, "knee_range_deg": 60.0,
                                                 "cadence_steps_per_min": 130.0})}
    assert rows["speed_m_s"] == "below" and rows["knee_range_deg"] == "within"
    assert rows["cadence_steps_per_min"] == "above" and rows["step_length_m"] == ""
