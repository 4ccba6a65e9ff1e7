"""RobotSink: SMPL poses in, servo goals out, on a real Dynamixel bus (contracts.md).

``open()`` connects, checks every servo's model, configures position mode and speed limits,
turns torque on holding the present pose and eases to the rest pose. ``send(rotations,
root_translation, time_s)`` retargets one pose and writes one sync write. In ``dance`` mode the
sink asks the live control loop for a look-ahead (``look_ahead_s``,
:class:`mdot_live.live.sinks.PoseSink`) and passes the coming poses to the retargeting. ``close()`` eases to
the rest pose, then torque off. As a context manager it closes on any exit: a normal end,
Ctrl-C, or an error; after a safe stop (hardware error, lost bus) torque is already off.

Stops (:mod:`mdot_live.core.shutdown`, this process's stop event): one during the ease at
``open()`` aborts it within a tick (servos held where they are, then torque off,
``StopRequested``); one that comes while ``close()`` eases to rest (a second Ctrl-C, when the
first is why it closes) ends the ease there, holds, and turns torque off.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mdot_live.core import shutdown
from mdot_live.core.errors import ConfigError
from mdot_live.live.sinks import LookAheadBuffer
from robot.dynamixel import DynamixelDriver
from robot.profile import RobotProfile, load_profile
from robot.retarget import DEFAULT_MODE, Retargeter, look_ahead_s


class RobotSink:
    """Drive a robot from SMPL poses.

    Parameters
    ----------
    profile : str, Path or RobotProfile
        Profile name (``"op3"``), YAML path, or a loaded profile.
    port : str, optional
        Serial device (the profile's when omitted).
    mode : {"stable", "dance", "upper", "full"}
        Retargeting mode (see :mod:`robot.retarget`).
    control_rate_hz : float, optional
        Ticks per second (the profile's when omitted), of the retargeting and of the driver.
    driver : DynamixelDriver, optional
        A ready driver (e.g. on the in-process virtual bus), built at the same control rate
        (ConfigError otherwise); built from ``port`` when omitted.
    preview_s : float, optional
        ``dance`` mode: the look-ahead asked of the live control loop, seconds
        (:data:`robot.retarget.PREVIEW_S` when omitted; 0: none). The other modes ask for none.
    """

    def __init__(self, profile: str | Path | RobotProfile = "op3", *, port: str | None = None,
                 mode: str = DEFAULT_MODE, control_rate_hz: float | None = None,
                 driver: DynamixelDriver | None = None, preview_s: float | None = None):
        self.profile = profile if isinstance(profile, RobotProfile) else load_profile(profile)
        self.retargeter = Retargeter(self.profile, mode, control_rate_hz,
                                     has_imu=getattr(self.profile, "imu", None) is not None)
        rate = self.retargeter.control_rate_hz
        self.driver = driver or DynamixelDriver(self.profile, port=port, control_rate_hz=rate)
        if not math.isclose(self.driver.control_rate_hz, rate):   # the write path's speed clip per tick
            raise ConfigError(f"the driver runs at {self.driver.control_rate_hz:g} Hz, the retargeting at "
                              f"{rate:g} Hz: build the driver with control_rate_hz={rate:g}")
        self.look_ahead_s = look_ahead_s(mode, preview_s)
        self._ahead = LookAheadBuffer(rate, self.look_ahead_s) if self.look_ahead_s > 0 else None
        self.is_open = False
        self._last_tick: int | None = None

    def open(self) -> "RobotSink":
        d = self.driver
        try:
            d.open()
            d.check_models()
            d.configure()
            d.start(ease_to=self.profile.rest_pose_rad(), stop=shutdown.requested)
        except BaseException:
            d.close(ease=False)
            raise
        self.retargeter.reset(d.last_goal_rad)
        self.is_open = True
        return self

    def send(self, rotations: np.ndarray, root_translation: np.ndarray | None = None,
             time_s: float | None = None, preview: list | None = None, *, ahead: list | None = None) -> np.ndarray:
        """Retarget one pose and send it; returns the joint angles sent (rad, profile order).

        ``root_translation`` is not executed (a servo humanoid does not travel); in ``dance``
        mode it and ``preview`` (the coming ticks' ``(rotations, root_translation)``) feed the
        step plan, and the driver's latest IMU reading the balance feedback. ``ahead``: the live
        control loop's look-ahead frames (:class:`mdot_live.live.sinks.PoseSink`), kept here and
        passed on as ``preview`` (when none is given and ``time_s`` is).
        """
        if self._ahead is not None and ahead is not None and time_s is not None:
            self._ahead.add(ahead)
            if preview is None:
                preview = self._ahead.preview(time_s, rotations, root_translation)
        ticks = 1
        if time_s is not None:                     # a pose the sink had no time for is a tick missed
            tick = round(float(time_s) * self.retargeter.control_rate_hz)
            if self._last_tick is not None:
                ticks = max(1, tick - self._last_tick)
            self._last_tick = tick
        imu = getattr(self.driver, "imu", None)
        return self.driver.write_goals(self.retargeter.retarget(rotations, root_translation, preview, imu, ticks))

    def close(self) -> None:
        """Ease to the rest pose, torque off, close the port (safe to call twice); a stop that comes
        while it eases lets the servos go where they are (held ``hold_s``, torque off)."""
        self.is_open = False
        self.driver.close(ease=True, stop=shutdown.since())

    def __enter__(self) -> "RobotSink":
        return self.open()

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()
