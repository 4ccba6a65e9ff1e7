"""Videos of the simulated robot, rendered afterwards from a trace (:mod:`sim.trace`).

The robot is drawn by pybullet's TinyRenderer in a client of its own (no physics: each frame
takes the torso pose and the simulated joint angles of the trace row at the frame's time), from a
camera that follows the torso's horizontal path (smoothed over about a second), onto a checker
floor drawn here with a soft shadow under the centre of mass. (TinyRenderer's cost grows with the
pixels a shape covers: a ground plane in the scene made a 640 x 360 frame 100 to 140 ms on the
development machine, the robot alone about 20 ms.) Beside it, the SMPL figure the robot was
retargeted from, in the same three-quarter view (:data:`mdot_live.export.video.AZIMUTH_DEG`, its left
on the image's right as the robot's). MP4 (H.264, the music muxed in when given) or GIF.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pybullet as pb

from mdot_live.core.errors import ConfigError, MdotError
from mdot_live.export.video import AZIMUTH_DEG, ELEVATION_DEG, mux_audio, project
from mdot_live.core.skeleton import JOINT_NAMES, PARENTS, forward_kinematics
from sim.simulator import disconnect

__all__ = ["RobotRenderer", "follow_path", "render_trace_video", "smpl_panel"]

ROBOT_PANEL = (640, 360)
"""Width and height of the robot's panel (px); the SMPL panel beside it is half as wide."""
_SKY_TOP, _SKY_LOW = np.array([176, 196, 222.0]), np.array([232, 238, 245.0])
_TILES = (np.array([214, 219, 226.0]), np.array([160, 172, 190.0]))
TILE_M = 0.2
"""Side of the floor's checker squares (m)."""
_SHADOW_M = 0.06
"""Spread (sigma) of the soft shadow under the centre of mass (m)."""
_BONE_RGB = [(40, 90, 200) if n.startswith("left") else (205, 50, 45) if n.startswith("right") else (35, 35, 40)
             for n in JOINT_NAMES]


def follow_path(xy: np.ndarray, rate_hz: float, *, smooth_s: float = 0.5) -> np.ndarray:
    """The camera's horizontal target per row: ``xy`` (T, 2) smoothed (Gaussian, sigma ``smooth_s``)."""
    from scipy.ndimage import gaussian_filter1d

    xy = np.asarray(xy, float)
    if len(xy) < 2:
        return xy.copy()
    return gaussian_filter1d(xy, sigma=max(smooth_s * rate_hz, 1.0), axis=0, mode="nearest")


class RobotRenderer:
    """The robot of a URDF posed from recorded states and drawn by TinyRenderer (no physics).

    Parameters
    ----------
    urdf_path : str or Path
    joint_names : sequence of str
        The order of the angles given to :meth:`frame` (joints not named stay at 0).
    size : (int, int)
        Width and height in pixels.
    azimuth_deg, elevation_deg : float
        Camera direction: azimuth 0 looks at the robot's front (from +x), positive turns towards
        its left (+y); elevation above the horizon.
    fov_deg : float
        Vertical field of view.
    """

    def __init__(self, urdf_path: str | Path, joint_names, *, size: tuple[int, int] = ROBOT_PANEL,
                 azimuth_deg: float = AZIMUTH_DEG, elevation_deg: float = ELEVATION_DEG, fov_deg: float = 40.0):
        self.width, self.height = int(size[0]), int(size[1])
        self.client = pb.connect(pb.DIRECT)
        c = self.client
        try:
            self.robot = pb.loadURDF(str(urdf_path), [0, 0, 0], useFixedBase=True, physicsClientId=c)
        except pb.error as exc:
            self.close()
            raise ConfigError(f"{urdf_path}: pybullet cannot load the URDF ({exc})") from exc
        index = {pb.getJointInfo(self.robot, i, physicsClientId=c)[1].decode(): i
                 for i in range(pb.getNumJoints(self.robot, physicsClientId=c))}
        missing = [j for j in joint_names if j not in index]
        if missing:
            self.close()
            raise ConfigError(f"{urdf_path}: no joint(s) {missing}")
        self._joints = [index[j] for j in joint_names]
        self._links = list(range(-1, pb.getNumJoints(self.robot, physicsClientId=c)))
        dyn = pb.getDynamicsInfo(self.robot, -1, physicsClientId=c)
        self._inertial = (list(dyn[3]), list(dyn[4]))   # the base's pose in pybullet is its inertial frame's
        a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
        self.forward = -np.array([math.cos(a) * math.cos(e), math.sin(a) * math.cos(e), math.sin(e)])
        right = np.cross(self.forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, self.forward)
        self._near, self._far = 0.05, 20.0
        self._proj = pb.computeProjectionMatrixFOV(fov_deg, self.width / self.height, self._near, self._far,
                                                   physicsClientId=c)
        tan_v = self._tan_v = math.tan(math.radians(fov_deg) / 2)
        xs = (2 * (np.arange(self.width) + 0.5) / self.width - 1) * tan_v * self.width / self.height
        ys = (1 - 2 * (np.arange(self.height) + 0.5) / self.height) * tan_v
        self._rays = self.forward + xs[None, :, None] * right + ys[:, None, None] * up   # (H, W, 3), per pixel
        elevation = self._rays[..., 2] / np.linalg.norm(self._rays, axis=-1)
        sky_w = np.clip(elevation / 0.4, 0, 1)[..., None]   # haze at the horizon, blue above
        self._sky = _SKY_LOW + (_SKY_TOP - _SKY_LOW) * sky_w
        self._floor_z = None
        self._floor_cache = None

    def _floor(self, eye: np.ndarray, shadow_xy: np.ndarray | None) -> np.ndarray:
        """Sky and checker floor seen from ``eye``, darkened around ``shadow_xy``: RGBA packed
        as ``(H, W)`` uint32.

        The camera only translates, so where each pixel's ray meets the floor, relative to the
        eye, is computed once per eye height.
        """
        if self._floor_z != eye[2]:
            dz = self._rays[..., 2]
            hit = dz < -1e-6
            t = np.where(hit, -eye[2] / np.where(hit, dz, -1.0), 0.0)
            fade = np.exp(-np.clip(t - 1.5, 0, None) / 1.5)[..., None]   # the far floor fades into the haze
            tiles = []
            for colour in _TILES:
                rgba = np.full((self.height, self.width, 4), 255, np.uint8)
                rgba[..., :3] = np.where(hit[..., None], colour * fade + _SKY_LOW * (1 - fade), self._sky)
                tiles.append(rgba.view(np.uint32)[..., 0])
            self._floor_z = eye[2]
            # metres and tiles from the eye to each pixel's floor point (clipped: the haze hides the far tiles)
            dx, dy = t * self._rays[..., 0], t * self._rays[..., 1]
            self._floor_cache = (hit, dx.astype(np.float32), dy.astype(np.float32),
                                 np.clip(dx / TILE_M, -500, 500).astype(np.float32),
                                 np.clip(dy / TILE_M, -500, 500).astype(np.float32), tiles)
        hit, dx, dy, tx, ty, (even, odd) = self._floor_cache
        ex, ey = eye[0] / TILE_M, eye[1] / TILE_M
        ix = (tx + np.float32(ex - math.floor(ex) + 1000)).astype(np.int32)   # floor(): all positive
        iy = (ty + np.float32(ey - math.floor(ey) + 1000)).astype(np.int32)
        out = np.where(((ix + iy + (math.floor(ex) + math.floor(ey))) & 1).astype(bool), odd, even)
        if shadow_xy is not None:
            r2 = (dx + np.float32(eye[0] - shadow_xy[0])) ** 2 + (dy + np.float32(eye[1] - shadow_xy[1])) ** 2
            near = hit & (r2 < (4 * _SHADOW_M) ** 2)
            rgba = out.view(np.uint8).reshape(self.height, self.width, 4)
            dark = 1 - 0.45 * np.exp(-r2[near] / (2 * _SHADOW_M ** 2))
            rgba[near, :3] = (rgba[near, :3] * dark[:, None]).astype(np.uint8)
        return out

    def _robot_box(self, view: np.ndarray, proj: np.ndarray) -> tuple[int, int, int, int] | None:
        """The pixels ``(x0, y0, x1, y1)`` the robot can cover: its links' bounding box projected."""
        c = self.client
        boxes = np.array([pb.getAABB(self.robot, i, physicsClientId=c) for i in self._links])   # (L, 2, 3)
        lo, hi = boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)
        corners = np.array([[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        clip = corners @ (proj @ view).T
        if (clip[:, 3] <= 1e-6).any():
            return 0, 0, self.width, self.height
        ndc = clip[:, :2] / clip[:, 3:]
        x0 = max(0, int(math.floor((ndc[:, 0].min() + 1) / 2 * self.width)) - 2)
        x1 = min(self.width, int(math.ceil((ndc[:, 0].max() + 1) / 2 * self.width)) + 2)
        y0 = max(0, int(math.floor((1 - ndc[:, 1].max()) / 2 * self.height)) - 2)
        y1 = min(self.height, int(math.ceil((1 - ndc[:, 1].min()) / 2 * self.height)) + 2)
        return (x0, y0, x1, y1) if x1 > x0 and y1 > y0 else None

    def frame(self, torso_pos, torso_quat_xyzw, angles_rad, *, target, distance_m: float,
              shadow_xy=None) -> np.ndarray:
        """An RGB frame ``(H, W, 3)`` uint8 of the robot in this pose.

        ``torso_pos`` / ``torso_quat_xyzw``: the torso link's frame (as in a trace); ``target``
        (3,): the point the camera looks at, from ``distance_m`` away; ``shadow_xy``: centre of
        the shadow on the floor (the centre of mass), None for none. TinyRenderer draws only
        the part of the image the robot's bounding box covers (an off-centre frustum of the same
        camera), onto the floor drawn here.
        """
        c = self.client
        base = pb.multiplyTransforms(list(map(float, torso_pos)), list(map(float, torso_quat_xyzw)),
                                     *self._inertial)
        pb.resetBasePositionAndOrientation(self.robot, base[0], base[1], physicsClientId=c)
        for j, q in zip(self._joints, angles_rad):
            pb.resetJointState(self.robot, j, float(q), physicsClientId=c)
        target = np.asarray(target, float)
        eye = target - distance_m * self.forward
        view = pb.computeViewMatrix(eye.tolist(), target.tolist(), [0, 0, 1], physicsClientId=c)
        out = self._floor(eye, None if shadow_xy is None else np.asarray(shadow_xy, float))
        box = self._robot_box(np.array(view).reshape(4, 4).T, np.array(self._proj).reshape(4, 4).T)
        if box is not None:
            x0, y0, x1, y1 = box
            n, tan_v = self._near, self._tan_v
            tan_h = tan_v * self.width / self.height
            left, right = (n * tan_h * (2 * x / self.width - 1) for x in (x0, x1))
            bottom, top = (n * tan_v * (1 - 2 * y / self.height) for y in (y1, y0))
            proj = pb.computeProjectionMatrix(left, right, bottom, top, n, self._far, physicsClientId=c)
            w, h = x1 - x0, y1 - y0
            _, _, rgba, _, seg = pb.getCameraImage(w, h, view, proj, shadow=0, renderer=pb.ER_TINY_RENDERER,
                                                   physicsClientId=c)
            rgba = np.ascontiguousarray(np.asarray(rgba, np.uint8).reshape(h, w, 4)).view(np.uint32)[..., 0]
            robot = np.asarray(seg).reshape(h, w) >= 0
            out[y0:y1, x0:x1] = np.where(robot, rgba, out[y0:y1, x0:x1])
        return out.view(np.uint8).reshape(self.height, self.width, 4)[..., :3]

    def close(self) -> None:
        self.client = disconnect(self.client)

    def __enter__(self) -> "RobotRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def smpl_panel(rotations: np.ndarray, size: tuple[int, int], *, height_m: float = 2.0) -> np.ndarray:
    """The SMPL figure of one pose, standing on a floor line: ``(H, W, 3)`` uint8.

    Three-quarter view (:func:`mdot_live.export.video.project`), left bones blue, right red, the
    midline dark. Drawn as the robot is asked to dance it: the root's heading (its turn about the
    vertical, which retargeting does not execute) and translation are left out, so the figure
    faces the camera as the robot does; the lowest joint stands on the floor. ``height_m``: the
    metres the panel's height shows.
    """
    from PIL import Image, ImageDraw

    w, h = int(size[0]), int(size[1])
    rot = np.array(rotations, np.float64)
    fwd = rot[0, :, 2]                                   # the root's forward (SMPL z) in the world
    yaw = math.atan2(fwd[0], fwd[2])
    cy, sy = math.cos(yaw), math.sin(yaw)
    rot[0] = np.array([[cy, 0.0, -sy], [0.0, 1.0, 0.0], [sy, 0.0, cy]]) @ rot[0]   # turn back about y
    pos, _ = forward_kinematics(rot)
    p2 = project(pos)
    scale = h / height_m
    floor_px = 0.9 * h
    px = w / 2 + (p2[:, 0] - p2[0, 0]) * scale
    py = floor_px - (p2[:, 1] - p2[:, 1].min()) * scale
    img = Image.new("RGB", (w, h), tuple(int(v) for v in _SKY_LOW))
    draw = ImageDraw.Draw(img)
    draw.rectangle([0, floor_px, w, h], fill=tuple(int(v) for v in _TILES[0]))
    draw.line([0, floor_px, w, floor_px], fill=(150, 160, 175), width=2)
    width = max(2, round(h / 60))
    for j in range(1, len(PARENTS)):
        p = PARENTS[j]
        draw.line([px[p], py[p], px[j], py[j]], fill=_BONE_RGB[j], width=width)
    for j in range(len(PARENTS)):
        r = width * 0.7
        draw.ellipse([px[j] - r, py[j] - r, px[j] + r, py[j] + r], fill=_BONE_RGB[j])
    head = JOINT_NAMES.index("head")
    r = 0.1 * scale
    draw.ellipse([px[head] - r, py[head] - 1.6 * r, px[head] + r, py[head] + 0.4 * r], outline=_BONE_RGB[head],
                 width=width)
    return np.asarray(img)


_FONTS: dict[int, object] = {}


def _label(img: np.ndarray, texts: list[tuple[tuple[int, int], str]]) -> None:
    """Write each ``(x, y), text`` into ``img`` (H, W, 3) uint8, in place (only the text's box is touched)."""
    from PIL import Image, ImageDraw, ImageFont

    size = max(12, img.shape[0] // 24)
    if size not in _FONTS:
        try:
            _FONTS[size] = ImageFont.load_default(size=size)
        except (TypeError, OSError):  # Pillow without FreeType: the small bitmap font
            _FONTS[size] = ImageFont.load_default()
    font = _FONTS[size]
    for (x, y), text in texts:
        _, _, tw, th = font.getbbox(text)
        box = img[y: y + th + 2, x: x + tw + 2]
        im = Image.fromarray(np.ascontiguousarray(box))
        ImageDraw.Draw(im).text((0, 0), text, fill=(30, 30, 35), font=font)
        box[...] = np.asarray(im)


def render_trace_video(path: str | Path, trace, *, urdf_path: str | Path | None = None, motion=None,
                       audio_path: str | Path | None = None, audio_offset_s: float = 0.0, fps: float = 25.0,
                       size: tuple[int, int] = ROBOT_PANEL, beside: bool = True, title: str | None = None,
                       seconds: float | None = None) -> Path:
    """The simulated robot of a trace, with the SMPL figure beside it, to ``.mp4`` or ``.gif``.

    Parameters
    ----------
    path : str or Path
        Output; the suffix picks the format.
    trace : dict or str or Path
        A :class:`sim.trace.SimTrace`'s arrays or a trace file.
    urdf_path : str or Path, optional
        The robot (default: the trace's profile's URDF).
    motion : mdot_live.core.motion.Motion, optional
        The SMPL figure from this motion (frame ``k`` at ``k / motion.fps`` s, a performance's
        recording) instead of the trace's own ``smpl_rotations``; the video then spans the motion.
    audio_path : str or Path, optional
        Music muxed into an ``.mp4`` from ``audio_offset_s`` seconds into the file.
    fps : float
        Frame rate; frame ``f`` shows the last trace row at or before ``f / fps`` s.
    size : (int, int)
        The robot panel's width and height; the SMPL panel (``beside``) is half as wide.
    title : str, optional
        Written in the robot panel's corner.
    seconds : float, optional
        Render only the first ``seconds``.

    Returns
    -------
    Path
    """
    import imageio.v2 as imageio

    from sim.trace import load_trace

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise MdotError(f"{path}: video must end in .mp4 or .gif")
    tr = trace if isinstance(trace, dict) else load_trace(trace)
    if len(tr["time_s"]) == 0:
        raise MdotError(f"{path}: nothing to render (the trace has no rows)")
    if urdf_path is None:
        from robot.profile import load_profile

        urdf_path = load_profile(str(tr["profile"])).urdf_path
    rate = float(tr["control_rate_hz"])
    t_rows = np.asarray(tr["time_s"], float)
    end_s = motion.duration_s if motion is not None else t_rows[-1] + 1.0 / rate
    n = max(int(math.floor(end_s * fps + 1e-9)), 1)
    if seconds is not None:
        n = min(n, max(int(seconds * fps), 1))
    times = np.arange(n) / fps
    rows = np.clip(np.searchsorted(t_rows, times + 1e-9, side="right") - 1, 0, len(t_rows) - 1)
    centre = follow_path(np.asarray(tr["torso_pos"])[:, :2], rate)
    stand_z = float(np.median(np.asarray(tr["torso_pos"])[: max(1, int(rate)), 2]))
    if motion is not None:
        smpl = motion.rotations[np.clip(np.round(times * motion.fps).astype(int), 0, motion.num_frames - 1)]
    else:
        smpl = np.asarray(tr["smpl_rotations"])[rows]
    w, h = int(size[0]) // 2 * 2, int(size[1]) // 2 * 2
    side = (w // 2) // 2 * 2
    names = [str(j) for j in tr["joint_names"]]
    with tempfile.TemporaryDirectory() as tmp, RobotRenderer(urdf_path, names, size=(w, h)) as renderer:
        video = Path(tmp) / ("video" + suffix) if (suffix == ".mp4" and audio_path) else path
        path.parent.mkdir(parents=True, exist_ok=True)
        if suffix == ".gif":
            writer = imageio.get_writer(video, mode="I", duration=1000.0 / fps, loop=0)
        else:
            writer = imageio.get_writer(video, fps=fps, codec="libx264", quality=7, macro_block_size=2,
                                        ffmpeg_log_level="error", ffmpeg_params=["-preset", "veryfast"])
        heading = title or f"robot ({tr['profile']}, {tr['mode']}, pybullet)"
        with writer:
            for f, k in enumerate(rows):
                target = (centre[k, 0], centre[k, 1], 0.68 * stand_z)
                img = renderer.frame(tr["torso_pos"][k], tr["torso_quat_xyzw"][k], tr["measured_rad"][k],
                                     target=target, distance_m=3.0 * stand_z, shadow_xy=tr["com"][k][:2])
                img = np.concatenate([img, smpl_panel(smpl[f], (side, h))] if beside else [img], axis=1)
                _label(img, [((8, 6), heading), ((8, h - h // 14), f"{times[f]:5.2f} s")]
                       + ([((w + 8, 6), "dancer (SMPL)")] if beside else []))
                writer.append_data(img)
        if video != path:
            mux_audio(video, Path(audio_path), path, audio_offset_s=audio_offset_s, duration_s=n / fps)
    return path
