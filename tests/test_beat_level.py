"""Bringing an offline beat track to its style's beat level (training data and ``mdot generate``)."""

import numpy as np

from mdot_live.beats.level import fix_beat_level


def test_beat_level_fix_halves_doubles_or_keeps():
    onset = np.zeros(50 * 30)
    beats = np.arange(0.3, 20.0, 0.3)  # tracked at twice a 0.6 s style tempo
    onset[np.round(beats[1::2] * 50).astype(int) - 1] = 1.0  # the odd beats are the strong ones
    fixed, info = fix_beat_level(beats, start_s=1.0, end_s=19.0, hint_s=0.6, onset=onset, onset_fps=50.0)
    assert info["action"] == "halved" and info["kept_parity"] == 1 and np.allclose(fixed, beats[1::2])
    slow = np.arange(0.0, 20.0, 1.2)
    fixed, info = fix_beat_level(slow, start_s=1.0, end_s=19.0, hint_s=0.6, onset=onset, onset_fps=50.0)
    assert info["action"] == "doubled" and np.allclose(np.diff(fixed), 0.6)
    same = np.arange(0.0, 20.0, 0.62)
    fixed, info = fix_beat_level(same, start_s=1.0, end_s=19.0, hint_s=0.6, onset=onset, onset_fps=50.0)
    assert info is None and fixed is same


def test_read_beat_times_reads_tracker_output_and_annotations(tmp_path):
    import pytest

    from mdot_live.beats.level import read_beat_times
    from mdot_live.core.errors import DataError

    out = tmp_path / "beats.txt"
    out.write_text("# time_s emitted_s confidence\n0.50 0.52 0.9\n\n1.00 1.01 0.8\n")
    np.testing.assert_array_equal(read_beat_times(out), [0.5, 1.0])
    ann = tmp_path / "song.beats"
    ann.write_text("0.25\t1\n0.75\t2\n")
    np.testing.assert_array_equal(read_beat_times(ann), [0.25, 0.75])
    ann.write_text("0.25\t1\nbeat\t2\n")
    with pytest.raises(DataError, match="line 2"):
        read_beat_times(ann)
    ann.write_text("1.0\n0.5\n")
    with pytest.raises(DataError, match="increasing"):
        read_beat_times(ann)
    with pytest.raises(DataError, match="not found"):
        read_beat_times(tmp_path / "none.txt")
