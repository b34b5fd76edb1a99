import numpy as np
import pytest
from conftest import analytic_pose, make_demo

from percussion_gym.demo.gaps import fill_short_gaps, handle_gaps
from percussion_gym.errors import DemonstrationError


def test_short_gaps_are_filled_by_interpolation_close_to_truth():
    d = make_demo(missing_ranges=[(0.5, 0.53)])
    filled, gaps = fill_short_gaps(d, max_fill_s=0.05)
    assert len(gaps) == 1 and not filled.missing.any()
    position, rotation = analytic_pose(filled.t)
    index = d.missing
    assert np.abs(filled.position[index] - position[index]).max() < 2e-4  # cubic over a 37 ms gap
    assert (filled.rotation[np.flatnonzero(index)] * rotation[np.flatnonzero(index)].inv()).magnitude().max() < 2e-3


def test_long_gaps_are_kept_reported_split_or_refused():
    d = make_demo(duration_s=4.0, missing_ranges=[(0.5, 0.52), (2.0, 2.3)])
    (kept,), report = handle_gaps(d, max_fill_s=0.05, long_gaps="keep")
    assert len(report.filled) == 1 and len(report.long) == 1
    assert report.long[0] == pytest.approx([2.0, 2.3], abs=1 / 300)
    assert kept.missing.sum() == d.missing.sum() - len(np.flatnonzero((d.t >= 0.5) & (d.t <= 0.52)))
    segments, report = handle_gaps(d, max_fill_s=0.05, long_gaps="split")
    assert len(segments) == 2 and not any(s.missing.any() for s in segments)
    assert segments[1].time_offset_s == pytest.approx(2.3 + 1 / 300, abs=1e-9)
    with pytest.raises(DemonstrationError, match=r"from 2\.00"):
        handle_gaps(d, max_fill_s=0.05, long_gaps="error")


def test_edges_are_trimmed_and_short_segments_dropped():
    d = make_demo(duration_s=4.0, missing_ranges=[(0.0, 0.1), (0.6, 0.9)])
    segments, report = handle_gaps(d, long_gaps="split")
    assert report.trimmed == [[0.0, pytest.approx(0.1, abs=1 / 300)]]
    assert len(report.dropped_segments) == 1  # 0.1..0.6 s is shorter than 1 s
    assert len(segments) == 1 and segments[0].time_offset_s > 0.9


def test_bad_policy_is_refused():
    with pytest.raises(DemonstrationError, match="long_gaps"):
        handle_gaps(make_demo(), long_gaps="drop")
