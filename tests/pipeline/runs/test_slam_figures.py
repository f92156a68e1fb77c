"""pipeline/runs/slam_figures.py: the choice of the cross-sequence figure's t_rel axis."""

from pipeline.runs.slam_figures import t_rel_axis_is_log


def test_t_rel_axis_is_log_only_for_a_wide_span():
    # the embedded world's table: urban tenths of a percent beside the highway's tens (0.11 .. 64.2: 584x)
    assert t_rel_axis_is_log([1.63, 0.23, 0.29, 0.75, 0.42, 64.20, 28.15, 0.11])
    # within 20x (and exactly 20x) a linear axis shows every bar
    assert not t_rel_axis_is_log([0.5, 1.0, 9.9])
    assert not t_rel_axis_is_log([0.5, 10.0])
    assert t_rel_axis_is_log([0.5, 10.1])
    # zero, missing (failed modes) and single values never ask for a log axis on their own
    assert not t_rel_axis_is_log([0.0, 5.0, None])
    assert not t_rel_axis_is_log([])
