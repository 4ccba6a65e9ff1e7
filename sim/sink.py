"""SimSink: the same interface as RobotSink, on the virtual bus wired to pybullet.

The unmodified :class:`robot.dynamixel.DynamixelDriver` talks through dynamixel-sdk to an
in-process :class:`sim.virtual_bus.VirtualBus`; the :class:`sim.simulator.Simulator` reads the
goal registers and writes back the simulated state. Headless unless ``gui``. ``trace`` keeps a
per-tick :class:`sim.trace.SimTrace` (commanded and simulated angles, torso, soles, contacts,
centre of mass) and writes it on close; ``video`` writes an MP4 or GIF of the robot, rendered
on close from that trace (:mod:`sim.video`: TinyRenderer, a camera following the torso),
optionally beside the SMPL figure.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from mdot_live.core.errors import ConfigError
from robot.dynamixel import DynamixelDriver
from robot.profile import RobotProfile, load_profile
from robot.retarget import DEFAULT_MODE
from robot.sink import RobotSink
from sim.simulator import Simulator
from sim.trace import SimTrace
from sim.virtual_bus import FaultPlan, VirtualBus
from sim.serial_port import VirtualPortHandler


class SimSink(RobotSink):
    """A simulated robot behind the real driver (see the module docstring).

    Parameters
    ----------
    profile : str, Path or RobotProfile
    mode : {"stable", "dance", "upper", "full"}
    gui : bool
        Open the pybullet GUI (needs a display) and pace in real time.
    video, video_path : str or Path, optional
        ``.mp4`` or ``.gif`` to write on close, at ``video_fps`` (either name).
    beside : bool
        Put the SMPL figure beside the robot in the video.
    trace : str, Path or bool, optional
        Keep the per-tick trace (``self.trace``); a path: also write it there (``.npz``) on
        close, whatever ends the run (Ctrl-C, a bus error).
    fixed_base : bool
        Bolt the torso in place instead of standing free.
    faults : FaultPlan, optional
        Bus faults to inject.
    preview_s : float, optional
        ``dance`` mode: the live look-ahead asked for (:class:`robot.sink.RobotSink`).
    """

    def __init__(self, profile: str | Path | RobotProfile = "op3", *, mode: str = DEFAULT_MODE, gui: bool = False,
                 video: str | Path | None = None, beside: bool = False, fixed_base: bool = False,
                 faults: FaultPlan | None = None, control_rate_hz: float | None = None, video_fps: float = 25.0,
                 video_path: str | Path | None = None, trace: str | Path | bool | None = None,
                 preview_s: float | None = None):
        video = video or video_path
        prof = profile if isinstance(profile, RobotProfile) else load_profile(profile)
        self.bus = VirtualBus.from_profile(prof, angles_rad=prof.rest_pose_rad(), faults=faults)
        self.bus.kinematic = False
        self.sim = Simulator(prof, self.bus, fixed_base=fixed_base, gui=gui)
        self.gui = gui
        self.port_handler = VirtualPortHandler(self.bus)
        driver = DynamixelDriver(prof, port_handler=self.port_handler, sleep=self._sim_sleep,
                                 control_rate_hz=control_rate_hz)
        super().__init__(prof, mode=mode, control_rate_hz=control_rate_hz, driver=driver, preview_s=preview_s)
        self.dt_s = self.driver.dt_s          # the simulator's control tick, the driver's
        self.video_path = Path(video) if video else None
        self.video_fps = video_fps
        self.beside = beside
        self.trace_path = Path(trace) if trace and trace is not True else None
        self.trace = (SimTrace(prof.joint_names, control_rate_hz=self.retargeter.control_rate_hz, mode=mode,
                               profile=prof.name) if trace or self.video_path is not None else None)
        self._t0: float | None = None
        self._wall0 = None

    def _sim_sleep(self, dt_s: float) -> None:
        self.sim.step_until(self.sim.time_s + dt_s, self.dt_s)
        self._pace()

    def _pace(self) -> None:
        if not self.gui:
            return
        if self._wall0 is None:
            self._wall0 = time.monotonic() - self.sim.time_s
        lag = self.sim.time_s - (time.monotonic() - self._wall0)
        if lag > 0:
            time.sleep(lag)

    def open(self) -> "SimSink":
        if self.video_path is not None and self.video_path.suffix.lower() not in (".mp4", ".gif"):
            raise ConfigError(f"{self.video_path}: video must be .mp4 or .gif")
        super().open()
        return self

    def send(self, rotations: np.ndarray, root_translation: np.ndarray | None = None,
             time_s: float | None = None, preview: list | None = None, *, ahead: list | None = None) -> np.ndarray:
        """Retarget, send through the driver, and simulate one control tick.

        ``time_s`` (stream seconds; the first call sets the origin) places the tick on the simulation clock; the
        commanded angles are compared with the simulated joints one tick later. ``preview`` and
        ``ahead``: :meth:`robot.sink.RobotSink.send`.
        """
        cmd = super().send(rotations, root_translation, time_s, preview, ahead=ahead)
        pose_s = self.sim.time_s if time_s is None else time_s
        if time_s is None:
            t = self.sim.time_s + self.dt_s
        else:
            if self._t0 is None:          # the first pose starts the dance's clock
                self._t0 = self.sim.time_s - time_s
            t = max(self._t0 + time_s + self.dt_s, self.sim.time_s)
        self.sim.step_until(t, self.dt_s)
        self.sim.record_tracking(cmd)
        if self.trace is not None:
            self.trace.append(pose_s, cmd, self.sim.joint_state()[0], self.sim.snapshot(), rotations)
        self._pace()
        return cmd

    def close(self) -> None:
        """Ease to rest and torque off (RobotSink), then write the trace and the video (once)."""
        try:
            super().close()
        finally:
            try:
                if self.trace is not None and len(self.trace):
                    if self.trace_path is not None:
                        self.trace.save(self.trace_path)
                    if self.video_path is not None:
                        from sim.video import render_trace_video

                        video, self.video_path = self.video_path, None
                        render_trace_video(video, self.trace.arrays(), urdf_path=self.profile.urdf_path,
                                           fps=self.video_fps, beside=self.beside)
                    self.trace_path = None
            finally:
                self.sim.close()
