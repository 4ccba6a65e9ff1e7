"""Beats: the activation network, the tempo/phase filter, meter and style guesses, the online tracker,
the beat grid, offline beats and the beat level (madmom's tracker, optional, in :mod:`mdot_live.beats.madmom`)."""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(__name__, submod_attrs={  # imported on first use
    "activation": [
        "BeatActivationEnsemble", "BeatActivationNet", "DEFAULT_BEAT_NETS", "FLUX_BANDS", "INPUT_RECIPES",
        "N_SHIPPED_NETS", "OnsetActivation", "SHIPPED_TAGS", "beat_net_file_name", "beat_net_inputs", "input_dim",
        "whole_file_inputs",
    ],
    "tempo": ["TempoPhaseFilter"],
    "meter": ["MeterGuess"],
    "style": ["STYLE_MISS_PROBABILITY", "STYLE_PRIOR_OCTAVES", "style_guess", "style_tracker_settings"],
    "tracker": ["BeatEvent", "MIN_MUSIC_BEATS", "OnlineBeatTracker", "heard_beats"],
    "grid": ["BeatGrid"],
    "level": ["BEAT_OVERHANG_S", "fit_beats_to_song", "fix_beat_level", "read_beat_times"],
    "offline": ["offline_beats"],
})
