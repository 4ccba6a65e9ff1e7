"""Dance style from what the tracker hears (meter and tempo), and the tracker's settings for a known style."""

from __future__ import annotations

import numpy as np

from mdot_live.core.errors import ConfigError

__all__ = ["STYLE_MISS_PROBABILITY", "STYLE_PRIOR_OCTAVES", "style_guess", "style_tracker_settings"]


#: Tempo prior width (octaves, sd of log2 tempo) and missed-beat probability of the tracker when the
#: dance style, and so its beat interval, is known: chosen on the trained-on dance songs
#: (docs/beats.md, "Product setting").
STYLE_PRIOR_OCTAVES = 0.3
STYLE_MISS_PROBABILITY = 0.1


def style_tracker_settings(beat_interval_s: float) -> dict:
    """Keyword arguments of :class:`OnlineBeatTracker` for music of a known style.

    Parameters
    ----------
    beat_interval_s : float
        The style's typical beat interval (e.g. the median over its training songs, which
        :meth:`mdot_live.dance.generator.Generator.beat_interval_hint_s` reads from the checkpoint), seconds.

    Returns
    -------
    settings : dict
        ``tempo_prior_bpm`` at that interval, ``tempo_prior_octaves`` = :data:`STYLE_PRIOR_OCTAVES`
        and ``miss_probability`` = :data:`STYLE_MISS_PROBABILITY`.
    """
    if not np.isfinite(beat_interval_s) or beat_interval_s <= 0:
        raise ConfigError(f"beat_interval_s must be a positive number of seconds, got {beat_interval_s!r}")
    return {"tempo_prior_bpm": 60.0 / float(beat_interval_s), "tempo_prior_octaves": STYLE_PRIOR_OCTAVES,
            "miss_probability": STYLE_MISS_PROBABILITY}


def style_guess(*, meter: int | None, tempo_bpm: float | None) -> str | None:
    """A dance style for the music: waltz in 3/4; in 4/4 by tempo (rumba slow, cha-cha, tango fast)."""
    if meter is None or tempo_bpm is None:
        return None
    if meter == 3:
        return "waltz"
    if tempo_bpm < 110:
        return "rumba"
    if tempo_bpm < 124:
        return "cha-cha"
    return "tango"
