"""Stick-figure videos and strips of motions on the canonical skeleton (matplotlib Agg + imageio).

- :func:`render_motions`: one or more motions side by side (optionally the raw 23 points as an
  extra panel), written as ``.mp4`` (H.264, music muxed in with imageio-ffmpeg's ffmpeg) or
  ``.gif``.
- :func:`render_strip`: a PNG with each motion's poses at fixed intervals along a row, like the
  paper's Fig. 4.

The camera is orthographic, three-quarter view (azimuth 35 deg, elevation 12 deg), following each
motion's root horizontally; left joints are drawn blue, right red, the midline black.
"""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path
from typing import Sequence

import numpy as np

from mdot_live.core.errors import MdotError
from mdot_live.core.motion import Motion
from mdot_live.core.skeleton import JOINT_NAMES, PARENTS, forward_kinematics

__all__ = ["POINT_EDGES", "mux_audio", "project", "render_motions", "render_strip"]

AZIMUTH_DEG = 35.0
ELEVATION_DEG = 12.0
_HALF_WIDTH_M = 1.1
"""Half the width of each panel's view (metres around the root)."""

POINT_EDGES: tuple[tuple[int, int], ...] = (
    (0, 1), (3, 12), (7, 16), (2, 3), (2, 12), (2, 7), (2, 16),
    (3, 4), (4, 5), (5, 6), (6, 22), (12, 13), (13, 21), (21, 14), (14, 15),
    (7, 8), (8, 9), (9, 10), (9, 11), (10, 11), (16, 17), (17, 18), (18, 19), (18, 20), (19, 20),
)
"""Lines between the Tang et al. 23 points for drawing (layout verified in docs/data.md)."""

_BONE_COLOURS = ["tab:blue" if n.startswith("left") else "tab:red" if n.startswith("right") else "black"
                 for n in JOINT_NAMES]


def project(positions: np.ndarray, *, azimuth_deg: float = AZIMUTH_DEG, elevation_deg: float = ELEVATION_DEG) -> np.ndarray:
    """Orthographic screen coordinates ``(..., 2)`` of world points ``(..., 3)`` (y up, metres)."""
    a, e = np.radians(azimuth_deg), np.radians(elevation_deg)
    x, y, z = positions[..., 0], positions[..., 1], positions[..., 2]
    sx = np.cos(a) * x - np.sin(a) * z
    depth = np.sin(a) * x + np.cos(a) * z
    sy = np.cos(e) * y - np.sin(e) * depth
    return np.stack([sx, sy], axis=-1)


def _segments(pos2d: np.ndarray) -> np.ndarray:
    """Bone segments ``(23, 2, 2)`` of one frame's projected joints ``(24, 2)``."""
    return np.stack([pos2d[list(PARENTS[1:])], pos2d[1:]], axis=1)


def _joint_positions(motion: Motion, fps: float) -> np.ndarray:
    """FK joint positions of ``motion`` resampled to ``fps`` (nearest frame; metres)."""
    pos, _ = forward_kinematics(motion.rotations.astype(np.float64), motion.root_translation.astype(np.float64))
    n_out = max(int(np.floor(motion.duration_s * fps + 1e-9)), 1)
    idx = np.clip(np.round(np.arange(n_out) / fps * motion.fps).astype(int), 0, motion.num_frames - 1)
    return pos[idx]


def _follow(root: np.ndarray, fps: float) -> np.ndarray:
    """Camera centre per frame: the root's horizontal path smoothed over about a second."""
    from scipy.ndimage import gaussian_filter1d

    c = root.copy()
    c[:, 1] = 0.0
    return gaussian_filter1d(c, sigma=max(fps * 0.5, 1.0), axis=0, mode="nearest") if len(c) > 1 else c


def render_motions(path: str | Path, motions: Sequence[Motion], titles: Sequence[str] | None = None, *,
                   audio_path: str | Path | None = None, audio_offset_s: float = 0.0,
                   points: np.ndarray | None = None, points_fps: float | None = None,
                   fps: float = 25.0, seconds: float | None = None, dpi: int = 60) -> Path:
    """Render motions side by side to ``path`` (``.mp4`` or ``.gif``).

    Parameters
    ----------
    path : str or Path
        Output file; the suffix picks the format.
    motions : sequence of Motion
        Drawn as stick figures, one panel each.
    titles : sequence of str, optional
        One per motion.
    audio_path : str or Path, optional
        Music muxed into an ``.mp4`` from ``audio_offset_s`` seconds into the file (ignored for gif).
    points : array, shape (T, 23, 3), optional
        Raw Tang et al. points in metres (world frame of ``motions[0]``), drawn in an extra panel
        with the first motion's skeleton in grey behind them, on ``motions[0]``'s camera.
    points_fps : float, optional
        Frame rate of ``points`` (default: ``motions[0].fps``).
    fps : float
        Video frame rate.
    seconds : float, optional
        Render only the first ``seconds``.
    dpi : int
        Resolution (each panel is 4 x 4.5 inches).

    Returns
    -------
    Path
    """
    import imageio.v2 as imageio
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise MdotError(f"{path}: video must end in .mp4 or .gif")
    if not motions:
        raise MdotError(f"{path}: nothing to render (no motions)")
    titles = list(titles) if titles is not None else [f"motion {i}" for i in range(len(motions))]
    pos = [_joint_positions(m, fps) for m in motions]
    n = min(len(p) for p in pos)
    if seconds is not None:
        n = min(n, max(int(seconds * fps), 1))
    centres = [_follow(p[:, 0], fps)[:n] for p in pos]
    panels = [(p[:n] - c[:, None], t) for p, c, t in zip(pos, centres, titles)]
    pts2d = None
    if points is not None:
        pfps = points_fps or motions[0].fps
        idx = np.clip(np.round(np.arange(n) / fps * pfps).astype(int), 0, len(points) - 1)
        pts2d = project(np.asarray(points, np.float64)[idx] - centres[0][:, None])
        ghost = project(panels[0][0])
    floor = min(float(np.percentile(p[..., 1].min(axis=1), 5)) for p, _ in panels)

    n_panels = len(panels) + (points is not None)
    fig, axes = plt.subplots(1, n_panels, figsize=(4 * n_panels, 4.5), dpi=dpi, squeeze=False)
    axes = axes[0]
    artists = []
    for ax, (p, title) in zip(axes, panels):
        ax.set_title(title, fontsize=11)
        lc = LineCollection(_segments(project(p[0])), colors=_BONE_COLOURS[1:], linewidths=3)
        ax.add_collection(lc)
        artists.append(("motion", lc, project(p)))
    if pts2d is not None:
        ax = axes[-1]
        ax.set_title("raw points (fit in grey)", fontsize=11)
        g = LineCollection(_segments(ghost[0]), colors="0.75", linewidths=4)
        ax.add_collection(g)
        pl = LineCollection(pts2d[0][np.array(POINT_EDGES)], colors="tab:green", linewidths=1.5)
        ax.add_collection(pl)
        (dots,) = ax.plot(pts2d[0, :, 0], pts2d[0, :, 1], "o", color="tab:green", ms=3)
        artists.append(("ghost", g, ghost))
        artists.append(("points", (pl, dots), pts2d))
    floor2d = project(np.array([0.0, floor, 0.0]))[1]
    for ax in axes:
        ax.set_xlim(-_HALF_WIDTH_M, _HALF_WIDTH_M)
        ax.set_ylim(floor2d - 0.15, floor2d + 2.1)
        ax.axhline(floor2d, color="0.6", lw=1)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    time_text = fig.text(0.01, 0.01, "", fontsize=9)
    fig.tight_layout()

    with tempfile.TemporaryDirectory() as tmp:
        video = Path(tmp) / ("video" + suffix) if (suffix == ".mp4" and audio_path) else path
        path.parent.mkdir(parents=True, exist_ok=True)
        if suffix == ".gif":
            writer = imageio.get_writer(video, mode="I", duration=1000.0 / fps, loop=0)  # ms (Pillow)
        else:
            writer = imageio.get_writer(video, fps=fps, codec="libx264", quality=7, macro_block_size=2,
                                        ffmpeg_log_level="error")
        with writer:
            for f in range(n):
                for kind, art, data in artists:
                    if kind == "points":
                        art[0].set_segments(data[f][np.array(POINT_EDGES)])
                        art[1].set_data(data[f, :, 0], data[f, :, 1])
                    else:
                        art.set_segments(_segments(data[f]))
                time_text.set_text(f"{f / fps:6.2f} s")
                fig.canvas.draw()
                frame = np.asarray(fig.canvas.buffer_rgba())[..., :3]
                frame = frame[: frame.shape[0] // 2 * 2, : frame.shape[1] // 2 * 2]  # even sizes for yuv420p
                writer.append_data(frame)
        plt.close(fig)
        if video != path:
            mux_audio(video, Path(audio_path), path, audio_offset_s=audio_offset_s, duration_s=n / fps)
    return path


def mux_audio(video: Path, audio: Path, out: Path, *, audio_offset_s: float, duration_s: float) -> None:
    """Copy ``video``'s stream and ``audio`` from ``audio_offset_s`` into ``out`` (AAC)."""
    import imageio_ffmpeg

    if not audio.is_file():
        raise MdotError(f"{audio}: audio file not found")
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-loglevel", "error", "-i", str(video),
           "-ss", f"{max(audio_offset_s, 0.0):.3f}", "-i", str(audio), "-map", "0:v", "-map", "1:a",
           "-c:v", "copy", "-c:a", "aac", "-b:a", "128k", "-t", f"{duration_s:.3f}", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise MdotError(f"{out}: ffmpeg could not mux {audio}: {res.stderr.strip()[-400:]}")


def render_strip(path_png: str | Path, motions: Sequence[Motion], titles: Sequence[str] | None = None, *,
                 interval_s: float = 1.0, max_poses: int = 12, spacing_m: float = 0.8, dpi: int = 80) -> Path:
    """A PNG with one row per motion: its pose every ``interval_s`` seconds, side by side.

    Poses are drawn from the same three-quarter view, each with its root moved to a fixed slot
    ``spacing_m`` apart (like the paper's Fig. 4); at most ``max_poses`` per row.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    path_png = Path(path_png)
    if not motions:
        raise MdotError(f"{path_png}: nothing to render (no motions)")
    titles = list(titles) if titles is not None else [f"motion {i}" for i in range(len(motions))]
    rows = []
    for m in motions:
        pos, _ = forward_kinematics(m.rotations.astype(np.float64), m.root_translation.astype(np.float64))
        times = np.arange(0.0, m.duration_s, interval_s)[:max_poses]
        idx = np.clip(np.round(times * m.fps).astype(int), 0, m.num_frames - 1)
        rows.append((pos[idx], times))
    n_cols = max(len(r[0]) for r in rows)
    fig, axes = plt.subplots(len(rows), 1, figsize=(1.1 * n_cols + 1, 2.6 * len(rows)), dpi=dpi, squeeze=False)
    for ax, (pos, times), title in zip(axes[:, 0], rows, titles):
        floor = pos[..., 1].min()
        for k, (p, t) in enumerate(zip(pos, times)):
            q = p.copy()
            q[:, [0, 2]] -= p[0, [0, 2]]
            q[:, 1] -= floor
            s = project(q) + np.array([k * spacing_m, 0.0])
            ax.add_collection(LineCollection(_segments(s), colors=_BONE_COLOURS[1:], linewidths=2))
            ax.text(k * spacing_m, -0.12, f"{t:.0f} s" if interval_s >= 1 else f"{t:.2f} s", ha="center", fontsize=8)
        ax.set_xlim(-spacing_m / 2, (n_cols - 0.5) * spacing_m)
        ax.set_ylim(-0.2, 2.0)
        ax.set_aspect("equal")
        ax.axis("off")
        ax.set_title(title, fontsize=10, loc="left")
    fig.tight_layout()
    path_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path_png)
    plt.close(fig)
    return path_png
