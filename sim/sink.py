"""SimSink: the same interface as RobotSink, on the virtual bus wired to pybullet.

The unmodified :class:`robot.dynamixel.DynamixelDriver` talks through dynamixel-sdk to an
in-process :class:`sim.virtual_bus.VirtualBus`; the :class:`sim.simulator.Simulator` reads the
goal registers and writes back the simulated state. Headless unless ``gui``; ``video`` writes
an MP4 or GIF (TinyRenderer), optionally beside the SMPL stick figure.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from mdot_live.errors import ConfigError
from robot.dynamixel import DynamixelDriver
from robot.profile import RobotProfile, load_profile
from robot.sink import RobotSink
from sim.simulator import Simulator
from sim.virtual_bus import FaultPlan, VirtualBus, VirtualPortHandler


def stick_figure(rotations: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A white-on-dark front view of the SMPL skeleton ``(H, W, 3)`` uint8 (no axes, no text)."""
    from mdot_live.skeleton import PARENTS, forward_kinematics

    h, w = size
    pos, _ = forward_kinematics(np.asarray(rotations, np.float64))
    img = np.full((h, w, 3), 30, np.uint8)
    scale = 0.42 * h
    px = w / 2 + pos[:, 0] * scale          # front view: the dancer's left (SMPL +x) is image right
    py = h * 0.45 - pos[:, 1] * scale
    for j in range(1, len(PARENTS)):
        p = PARENTS[j]
        n = int(max(abs(px[j] - px[p]), abs(py[j] - py[p]))) + 2
        xs = np.clip(np.linspace(px[p], px[j], n).round().astype(int), 0, w - 1)
        ys = np.clip(np.linspace(py[p], py[j], n).round().astype(int), 0, h - 1)
        for d in (-1, 0, 1):
            img[np.clip(ys + d, 0, h - 1), xs] = (240, 200, 80) if j in (1, 4, 7, 10, 16, 18, 20, 22) else (230, 230, 230)
    return img


class SimSink(RobotSink):
    """A simulated robot behind the real driver (see the module docstring).

    Parameters
    ----------
    profile : str, Path or RobotProfile
    mode : {"stable", "full", "upper"}
    gui : bool
        Open the pybullet GUI (needs a display) and pace in real time.
    video, video_path : str or Path, optional
        ``.mp4`` or ``.gif`` to write, at ``video_fps`` (either name).
    beside : bool
        Put the SMPL stick figure beside the robot in the video.
    fixed_base : bool
        Bolt the torso in place instead of standing free.
    faults : FaultPlan, optional
        Bus faults to inject.
    """

    def __init__(self, profile: str | Path | RobotProfile = "op3", *, mode: str = "stable", gui: bool = False,
                 video: str | Path | None = None, beside: bool = False, fixed_base: bool = False,
                 faults: FaultPlan | None = None, control_rate_hz: float | None = None, video_fps: float = 25.0,
                 video_path: str | Path | None = None):
        video = video or video_path
        prof = profile if isinstance(profile, RobotProfile) else load_profile(profile)
        self.bus = VirtualBus.from_profile(prof, angles_rad=prof.rest_pose_rad(), faults=faults)
        self.bus.kinematic = False
        self.sim = Simulator(prof, self.bus, fixed_base=fixed_base, gui=gui)
        self.gui = gui
        self.port_handler = VirtualPortHandler(self.bus)
        driver = DynamixelDriver(prof, port_handler=self.port_handler, sleep=self._sim_sleep)
        super().__init__(prof, mode=mode, control_rate_hz=control_rate_hz, driver=driver)
        self.dt_s = 1.0 / self.retargeter.control_rate_hz
        self.video_path = Path(video) if video else None
        self.video_fps = video_fps
        self.beside = beside
        self._writer = None
        self._next_frame_s = 0.0
        self._last_rotations = None
        self._t0: float | None = None
        self._wall0 = None

    def _sim_sleep(self, dt_s: float) -> None:
        self.sim.step_until(self.sim.time_s + dt_s, self.dt_s)
        self._pace()
        self._frame()

    def _pace(self) -> None:
        if not self.gui:
            return
        if self._wall0 is None:
            self._wall0 = time.monotonic() - self.sim.time_s
        lag = self.sim.time_s - (time.monotonic() - self._wall0)
        if lag > 0:
            time.sleep(lag)

    def open(self) -> "SimSink":
        if self.video_path is not None:
            import imageio.v2 as imageio

            suffix = self.video_path.suffix.lower()
            if suffix not in (".mp4", ".gif"):
                raise ConfigError(f"{self.video_path}: video must be .mp4 or .gif")
            self.video_path.parent.mkdir(parents=True, exist_ok=True)
            if suffix == ".mp4":
                kw = {"fps": self.video_fps, "codec": "libx264", "quality": 7, "macro_block_size": 8}
            else:
                kw = {"duration": 1000.0 / self.video_fps, "loop": 0}
            self._writer = imageio.get_writer(self.video_path, **kw)
        super().open()
        return self

    def send(self, rotations: np.ndarray, root_translation: np.ndarray | None = None,
             time_s: float | None = None) -> np.ndarray:
        """Retarget, send through the driver, and simulate one control tick.

        ``time_s`` (stream seconds; the first call sets the origin) places the tick on the simulation clock; the
        commanded angles are compared with the simulated joints one tick later.
        """
        cmd = super().send(rotations, root_translation, time_s)
        self._last_rotations = rotations
        if time_s is None:
            t = self.sim.time_s + self.dt_s
        else:
            if self._t0 is None:          # the first pose starts the dance's clock
                self._t0 = self.sim.time_s - time_s
            t = max(self._t0 + time_s + self.dt_s, self.sim.time_s)
        self.sim.step_until(t, self.dt_s)
        self.sim.record_tracking(cmd)
        self._pace()
        self._frame()
        return cmd

    def _frame(self) -> None:
        if self._writer is None or self.sim.time_s + 1e-9 < self._next_frame_s:
            return
        self._next_frame_s = self.sim.time_s + 1.0 / self.video_fps
        img = self.sim.render()
        if self.beside:
            rot = self._last_rotations if self._last_rotations is not None else np.tile(np.eye(3), (24, 1, 1))
            img = np.concatenate([img, stick_figure(rot, img.shape[:2])], axis=1)
        self._writer.append_data(img)

    def close(self) -> None:
        try:
            super().close()
        finally:
            if self._writer is not None:
                self._writer.close()
                self._writer = None
            self.sim.close()
