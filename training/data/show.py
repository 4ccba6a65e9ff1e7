"""A Tang et al. sequence's fit beside its raw points, as a video with its music (``mdot data show``)."""

from __future__ import annotations

from pathlib import Path

from mdot_live.core.motion import Motion
from mdot_live.export.video import render_motions
from training.data.dataset import load_sequence
from training.data.ik import fit_points

__all__ = ["show_sequence"]


def show_sequence(folder: str | Path, out: str | Path, *, seconds: float | None = None, fps: float = 25.0) -> Path:
    """Render a Tang et al. sequence's fit beside its raw points, with its music (file timing).

    The music starts at ``start_position / 25`` s into ``audio.mp3`` (the files' own timing, the
    one the fit is checked against); motion-only folders render silent.
    """
    seq = load_sequence(folder)
    fit = fit_points(seq.points_cm, name=seq.name)
    motion = Motion(fit.rotations, fit.root_translation, seq.fps, meta={"name": seq.name})
    title = (f"{seq.name} ({seq.style}) fit: MPJPE {fit.mpjpe_cm:.1f} cm")
    # Points into the fit's frame: the fit is the performer divided by its scale.
    points_m = seq.points_cm / 100.0 / fit.scale
    return render_motions(out, [motion], [title], audio_path=seq.audio_path if seq.has_audio else None,
                          audio_offset_s=seq.start_frame / seq.fps, points=points_m, points_fps=seq.fps,
                          fps=fps, seconds=seconds)
