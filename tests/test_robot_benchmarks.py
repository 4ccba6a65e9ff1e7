"""The robot benchmarks' pieces that need no simulation: random dances and the summary."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from mdot_live.core import rotations as R
from sim.play import random_dance

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import robot_dataset  # noqa: E402


def test_random_dance_is_deterministic_per_seed_and_in_range():
    a, b, c = random_dance(3), random_dance(3), random_dance(4)
    assert a.num_frames == 750 and a.fps == 25.0 and a.rotations.shape == (750, 24, 3, 3)
    np.testing.assert_array_equal(a.rotations, b.rotations)
    assert not np.allclose(a.rotations, c.rotations)
    assert not a.root_translation.any()
    amp = np.degrees(a.meta["amplitude_rad"])
    assert amp.shape == (24, 3) and amp.min() >= 5.0 and amp.max() <= 50.0
    assert (0.1 <= a.meta["frequency_hz"]).all() and (a.meta["frequency_hz"] <= 0.5).all()
    aa = np.degrees(R.matrix_to_axis_angle(a.rotations.astype(np.float64)))
    assert np.abs(aa).max() <= 50.0 + 1e-3                      # every component within its amplitude
    assert (np.abs(aa) <= amp + 1e-3).all()
    assert np.abs(aa).max() > 40.0                              # and it uses the range
    short = random_dance(3, duration_s=2.0, fps=50.0)
    assert short.num_frames == 100


def _report(mode, set_, seconds, falls, steps=None, thigh=10.0, **kw):
    r = {"mode": mode, "set": set_, "seconds": seconds, "falls": falls, "self_collisions": kw.get("coll", 0),
         "max_tilt_deg": kw.get("tilt", 5.0), "tracking_rms_deg": kw.get("rms", 1.0),
         "limit_violations": kw.get("lim", 0), "velocity_violations": kw.get("vel", 0),
         "bus_errors": kw.get("bus", 0),
         "direction_error_deg": {"upper_arm": 1.0, "forearm": 2.0, "thigh": thigh, "shank": 2 * thigh},
         "leg_error_seen_deg": {"thigh": thigh / 2, "shank": thigh}, "leg_floor_upright_deg": {"thigh": 7.0, "shank": 8.0}}
    if steps is not None:
        hits, ref, est = steps
        p, rc = (hits / est if est else 0.0), (hits / ref if ref else 0.0)
        r["steps"] = {"f": 2 * p * rc / (p + rc) if p + rc else 0.0, "precision": p, "recall": rc,
                      "reference": ref, "estimate": est, "ratio": est / ref if ref else math.nan}
    return r


def test_summary_pools_steps_and_adds_totals():
    reports = [
        _report("dance", "dataset", 60.0, 0, steps=(3, 4, 6), thigh=10.0, coll=1, lim=2),
        _report("dance", "dataset", 120.0, 2, steps=(7, 10, 7), thigh=40.0, vel=3, bus=1, tilt=50.0),
        _report("dance", "random", 30.0, 1, steps=(0, 5, 0), thigh=20.0),
        _report("stable", "random", 30.0, 0),
    ]
    s = robot_dataset.summarise(reports)
    assert set(s) == {"dance", "stable"}
    assert list(s["dance"]) == ["dataset", "random", "all"]
    d = s["dance"]["dataset"]
    assert d["dances"] == 2 and d["minutes"] == 3.0 and d["falls"] == 2 and d["dances_with_a_fall"] == 1
    assert d["falls_per_min"] == pytest.approx(2 / 3)
    assert (d["self_collisions"], d["limit_violations"], d["velocity_violations"], d["bus_errors"]) == (1, 2, 3, 1)
    assert d["max_tilt_deg"] == 50.0
    assert d["direction_error_deg"]["thigh"] == pytest.approx((10 * 60 + 40 * 120) / 180)   # time-weighted
    assert d["direction_error_deg"]["shank"] == pytest.approx(2 * (10 * 60 + 40 * 120) / 180)
    assert d["leg_error_seen_deg"]["thigh"] == pytest.approx((5 * 60 + 20 * 120) / 180)
    assert d["leg_floor_upright_deg"] == pytest.approx({"thigh": 7.0, "shank": 8.0})
    st = d["steps"]                       # pooled: 10 hits of 14 human and 13 robot lift-offs
    assert (st["hits"], st["reference"], st["estimate"]) == (10, 14, 13)
    assert st["precision"] == pytest.approx(10 / 13) and st["recall"] == pytest.approx(10 / 14)
    assert st["f"] == pytest.approx(2 * 10 / (14 + 13))
    assert st["ratio"] == pytest.approx(13 / 14)
    a = s["dance"]["all"]
    assert a["dances"] == 3 and a["minutes"] == 3.5 and a["falls"] == 3 and a["dances_with_a_fall"] == 2
    assert (a["steps"]["hits"], a["steps"]["reference"], a["steps"]["estimate"]) == (10, 19, 13)
    assert a["steps"]["f"] == pytest.approx(2 * 10 / (19 + 13))
    assert a["direction_error_deg"]["thigh"] == pytest.approx((10 * 60 + 40 * 120 + 20 * 30) / 210)
    assert s["stable"]["all"]["steps"] is None                   # no step report outside dance mode
    table = robot_dataset.markdown_table(s)
    assert table.count("\n") == 2 + 3 + 2 - 1 and "| dance | **all** | 3 | 3.5 | 3 (0.86) | 2 |" in table
    assert "| 30.0 / 60.0 | 15.0 / 30.0 | 7.0 / 8.0 |" in table.splitlines()[2]       # pelvis frame, as seen, the upright floor


def test_push_window_slices_the_dance():
    m = random_dance(0, duration_s=20.0)
    part, at = robot_dataset.window(m, 10.0, 3.0, 2.0)
    assert part.fps == m.fps and at == pytest.approx(3.0)
    assert part.duration_s == pytest.approx(5.0, abs=2 / m.fps)
    np.testing.assert_array_equal(part.rotations[0], m.rotations[175])
