"""Profiles: the shipped ones load; contradictions are refused naming the line; calibration."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mdot_live.core.errors import ConfigError
from robot.profile import calibration_path_for, load_profile, save_calibration
from robot.tables import AX_12A, MODELS, XM430_W350, Reg

OP3_YAML = (Path(__file__).resolve().parents[1] / "configs" / "robots" / "op3.yaml").read_text()


def test_shipped_profiles():
    op3 = load_profile("op3")
    assert op3.protocol == 2.0 and op3.ids == list(range(1, 21)) and op3.num_servos == 20
    assert op3.joint_names[:2] == ["r_sho_pitch", "l_sho_pitch"]
    assert all(s.model is XM430_W350 for s in op3.servos)
    ax = load_profile("bioloid_ax12")
    assert ax.protocol == 1.0 and ax.ids == list(range(1, 19)) and all(s.model is AX_12A for s in ax.servos)
    s = op3.servos[0]
    assert s.to_ticks(0.0) == 2048 and s.to_ticks(math.pi / 2) == 2048 - 1024   # direction -1
    assert ax.servos[1].to_ticks(math.radians(150)) == 1023


def test_tables_are_consistent():
    for m in MODELS.values():
        regs = sorted(m.registers.values(), key=lambda r: r.address)
        for a, b in zip(regs, regs[1:]):
            assert a.address + a.size <= b.address, (m.name, a, b)
        assert m[Reg.GOAL_POSITION].address >= m.eeprom_end
    assert XM430_W350[Reg.GOAL_POSITION].address == 116 and AX_12A[Reg.GOAL_POSITION].address == 30


def _write(tmp_path, text):
    p = tmp_path / "bot.yaml"
    p.write_text(text)
    return p


def _line_of(text, needle):
    return next(i for i, ln in enumerate(text.splitlines(), 1) if needle in ln)


@pytest.mark.parametrize("old, new, message", [
    ("joint: r_knee,", "joint: r_kneee,", "unknown joint 'r_kneee'"),
    ("joint: l_knee, id: 14,", "joint: l_knee, id: 13,", "duplicate ID 13"),
    ("joint: l_knee, id: 14, model: XM430-W350, direction: 1, zero_offset_ticks: 0, min_deg: 0, max_deg: 120",
     "joint: l_knee, id: 14, model: XM430-W350, direction: 1, zero_offset_ticks: 2000, min_deg: 0, max_deg: 120",
     "outside the XM430-W350 range"),
    ("min_deg: -90, max_deg: 25, velocity_limit_dps: 240}\n  - {joint: l_hip_pitch",
     "min_deg: -120, max_deg: 25, velocity_limit_dps: 240}\n  - {joint: l_hip_pitch", "outside the URDF range"),
    ("joint: head_tilt, id: 20, model: XM430-W350", "joint: head_tilt, id: 20, model: AX-12A", "speaks Protocol 1.0"),
    ("velocity_limit_dps: 200}\n  - {joint: head_tilt", "velocity_limit_dps: 900}\n  - {joint: head_tilt", "velocity_limit_dps 900"),
])
def test_contradictions_name_the_line(tmp_path, old, new, message):
    assert old in OP3_YAML
    text = OP3_YAML.replace(old, new, 1)
    line = _line_of(text, new.splitlines()[0])
    with pytest.raises(ConfigError, match=rf"bot.yaml:{line}: .*{message}"):
        load_profile(_write(tmp_path, text))


def test_rest_pose_outside_limits_and_unknown_profile(tmp_path):
    text = OP3_YAML.replace("l_knee: 30", "l_knee: 130")
    with pytest.raises(ConfigError, match="rest pose l_knee = 130"):
        load_profile(_write(tmp_path, text))
    with pytest.raises(ConfigError, match="unknown robot profile 'nope'.*op3"):
        load_profile("nope")


def test_calibration_round_trip(tmp_path):
    p = _write(tmp_path, OP3_YAML)
    prof = load_profile(p)
    save_calibration(prof, {"r_knee": 12, "l_el": -7})
    assert calibration_path_for(p).is_file()
    cal = load_profile(p)
    assert cal.servos[cal.index("r_knee")].zero_offset_ticks == 12
    assert cal.servos[cal.index("r_knee")].to_ticks(0.0) == 2060
    np.testing.assert_allclose(cal.to_rad(cal.to_ticks(cal.rest_pose_rad())), cal.rest_pose_rad(), atol=2e-3)
    calibration_path_for(p).write_text("zero_offset_ticks: {r_kneee: 3}\n")
    with pytest.raises(ConfigError, match="r_kneee"):
        load_profile(p)
