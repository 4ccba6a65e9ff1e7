"""The recording says what was heard (issue 20): the ``.npz`` of a performance keeps its style,
meter, tempo and announced beats beside the motion; ``mdot perform --report`` writes the run's
figures; the dance starts within 3 s of the music's first beat, holding the idle pose until then."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mdot_live.audio.sources import ArraySource
from mdot_live.cli import main
from mdot_live.core.errors import DataError
from mdot_live.export.npz import load_npz, read_npz, save_npz
from mdot_live.live.performance import BEAT_TIMES_COLUMNS, Performance, PerformanceConfig
from mdot_live.live.recorder import Recorder
from mdot_live.live.scheduler import idle_pose
from test_perform import fake_generator  # noqa: F401  (a fixture)
from test_stream import SR, FakeGenerator, ListSink, music, tracker

KEYS = {"style", "style_note", "meter", "tempo_bpm", "beat_times", "beat_times_columns"}


def _perform(tmp_path, *sinks, duration_s=8.0, style="cha-cha"):
    m = music(duration_s=duration_s)
    rec = Recorder(tmp_path / "take.npz", rate_hz=50.0)
    watch = ListSink()
    perf = Performance(ArraySource(m.y, sr=SR, fast=True), FakeGenerator(), [rec, watch, *sinks], tracker=tracker(),
                       config=PerformanceConfig(style=style))
    rec.extra = perf.recording_keys
    return perf.run(), read_npz(tmp_path / "take.npz"), watch, m


def _assert_keys_match(data, report):
    assert KEYS <= set(data)
    bt = data["beat_times"]
    assert bt.shape == (len(report.beats), 3) and bt.dtype == np.float64
    assert list(data["beat_times_columns"]) == list(BEAT_TIMES_COLUMNS) == ["announced_at_s", "beat_s", "interval_s"]
    np.testing.assert_array_equal(bt, report.beat_times())
    np.testing.assert_array_equal(bt[:, 0], [b.emitted_s for b in report.beats])  # exactly the announced beats
    np.testing.assert_array_equal(bt[:, 1], [b.time_s for b in report.beats])
    np.testing.assert_array_equal(bt[:, 2], [b.interval_s for b in report.beats])
    assert str(data["style"]) == (report.style or "") and str(data["style_note"]) == report.style_note
    assert int(data["meter"]) == report.meter and data["meter"].dtype.kind == "i"
    np.testing.assert_equal(float(data["tempo_bpm"]), report.tempo_bpm)


def test_the_recording_keeps_what_the_performance_heard(tmp_path):
    report, data, _, _ = _perform(tmp_path)
    _assert_keys_match(data, report)
    assert len(report.beats) >= 10 and (np.diff(data["beat_times"][:, 1]) > 0).all()
    assert (data["beat_times"][:, 0] < data["beat_times"][:, 1]).all()  # each announced ahead of its time
    assert str(data["style"]) == "cha-cha" and int(data["meter"]) in (0, 3, 4)
    assert abs(float(data["tempo_bpm"]) - 120.0) < 6.0
    motion = load_npz(tmp_path / "take.npz")  # the motion reader ignores the extra keys
    assert motion.num_frames == data["smpl_poses"].shape[0] and motion.fps == 50.0


def test_an_interrupted_recording_keeps_the_keys_known_so_far(tmp_path):
    report, data, _, _ = _perform(tmp_path, ListSink(interrupt_after=200))
    assert report.interrupted and 0 < len(report.beats)
    _assert_keys_match(data, report)
    assert data["beat_times"][-1, 0] <= 200 / 50.0 + 0.1  # no beat announced after the stop
    assert load_npz(tmp_path / "take.npz").num_frames == 201
    assert not (tmp_path / "take.npz.frames").exists()


def test_silence_records_no_beat_and_unknown_meter_and_tempo(tmp_path):
    rec = Recorder(tmp_path / "quiet.npz", rate_hz=50.0)
    perf = Performance(ArraySource(np.zeros(3 * SR, np.float32), sr=SR, fast=True), FakeGenerator(), [rec],
                       tracker=tracker(), config=PerformanceConfig(style="auto"))
    rec.extra = perf.recording_keys
    report = perf.run()
    data = read_npz(tmp_path / "quiet.npz")
    assert not report.beats and data["beat_times"].shape == (0, 3)
    assert str(data["style"]) == "" and int(data["meter"]) == 0 and np.isnan(data["tempo_bpm"])


def test_the_idle_pose_is_held_until_the_first_beat_is_announced(tmp_path):
    report, _, watch, m = _perform(tmp_path)
    first = report.beats[0]
    rot0, trans0 = FakeGenerator().start_pose("cha-cha", 0)
    before = [(t, r, x) for t, r, x in watch.poses if t < first.emitted_s]
    assert len(before) >= 0.5 * 50  # the music starts at 0.5 s: at least that long idle
    for t, rot, trans in before:
        want_rot, want_trans = idle_pose(t, np.asarray(trans0, np.float64), np.asarray(rot0, np.float64))
        np.testing.assert_allclose(rot, want_rot, atol=1e-6)
        np.testing.assert_allclose(trans, want_trans, atol=1e-6)
    assert first.time_s - m.beat_times_s[0] < 3.0


def test_a_broken_extra_is_said_and_the_motion_still_written(tmp_path, capsys):
    rec = Recorder(tmp_path / "x.npz", rate_hz=50.0, extra=lambda: 1 / 0)
    with rec:
        rec.send(np.repeat(np.eye(3)[None], 24, axis=0), np.zeros(3), 0.0)
    assert "without its extra keys (ZeroDivisionError" in capsys.readouterr().err
    assert set(read_npz(tmp_path / "x.npz")) == {"smpl_poses", "smpl_trans", "fps"}


def test_save_npz_refuses_extras_that_replace_the_motion_or_need_pickles(tmp_path):
    motion = load_npz(_one_frame(tmp_path))
    with pytest.raises(DataError, match="fps would replace"):
        save_npz(tmp_path / "a.npz", motion, {"fps": 30.0})
    with pytest.raises(DataError, match="odd are not plain arrays"):
        save_npz(tmp_path / "a.npz", motion, {"odd": {"a": 1}})


def _one_frame(tmp_path):
    rec = Recorder(tmp_path / "one.npz", rate_hz=50.0)
    with rec:
        rec.send(np.repeat(np.eye(3)[None], 24, axis=0), np.zeros(3), 0.0)
    return tmp_path / "one.npz"


def test_perform_report_and_recording_on_the_demo_music(tmp_path, capsys):
    """The shipped checkpoint on 8 s of demo music: the keys, the report, the first beat within 3 s."""
    rec, rep = tmp_path / "p.npz", tmp_path / "r" / "run.json"
    assert main(["perform", "--fast", "--input", "demo", "--duration-s", "8", "--output", "record", "--record",
                 str(rec), "--no-video", "--quiet", "--report", str(rep)]) == 0
    assert f"report: {rep}" in capsys.readouterr().out
    data = read_npz(rec)
    assert KEYS <= set(data) and data["beat_times"].shape[1] == 3
    assert str(data["style"]) == "cha-cha" and int(data["meter"]) == 4
    figures = json.loads(rep.read_text())  # standard JSON: no NaN
    for key in ("input", "duration_s", "style", "style_note", "meter", "tempo_bpm", "beats_danced", "first_beat_s",
                "first_music_beat_s", "first_beat_delay_s", "latency_p50_ms", "latency_p99_ms", "underruns",
                "jitter_p50_ms", "jitter_p99_ms", "dropped_blocks", "beats"):
        assert key in figures, key
    assert figures["input"] == "demo" and figures["style"] == "cha-cha" and figures["meter"] == 4
    assert figures["first_music_beat_s"] == 0.5 and "demo" in figures["first_music_beat_from"]
    assert 0.0 <= figures["first_beat_delay_s"] < 3.0
    assert figures["beats_danced"] == len(figures["beats"]) == len(data["beat_times"])
    np.testing.assert_array_equal([[b["announced_at_s"], b["beat_s"], b["interval_s"]] for b in figures["beats"]],
                                  data["beat_times"])
    assert figures["first_beat_s"] == data["beat_times"][0, 1]


def test_perform_report_on_a_file_takes_the_music_beats_from_librosa(fake_generator, tmp_path):  # noqa: F811
    import soundfile as sf

    from test_perform import perform_args
    from mdot_live.audio.synth import synth_music

    m = synth_music(bpm=120.0, meter=4, duration_s=6.0, sr=44100, start_s=0.5)
    song = tmp_path / "song.wav"
    sf.write(song, m.y, 44100)
    rep = tmp_path / "run.json"
    assert main(perform_args(song, tmp_path / "f.npz", "--report", str(rep))) == 0
    figures = json.loads(rep.read_text())
    assert figures["input"] == str(song) and "librosa" in figures["first_music_beat_from"]
    assert abs(figures["first_music_beat_s"] - 0.5) < 0.1
    assert figures["first_beat_delay_s"] == pytest.approx(figures["first_beat_s"] - figures["first_music_beat_s"])
    assert figures["jitter_p50_ms"] is None or figures["jitter_p50_ms"] >= 0  # NaN is null
    data = read_npz(tmp_path / "f.npz")
    assert data["beat_times"].shape == (figures["beats_danced"], 3)
