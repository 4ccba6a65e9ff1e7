"""The dataset side of training: the Tang et al. files, their download, inverse kinematics onto SMPL,
re-timing to the music's beats, preparation into a cache, and beat segments."""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(__name__, submod_attrs={  # imported on first use
    "dataset": [
        "DANCE_FPS", "NUM_POINTS", "STYLES", "TangSequence", "check_song_duration", "danced_span_frames",
        "danced_span_s", "list_sequences", "load_sequence", "song_duration_s", "style_of", "write_sequence",
    ],
    "download": ["DEFAULT_URL", "download_archive", "download_dataset", "find_dataset_root"],
    "ik": [
        "IKResult", "PointMap", "bone_direction_errors_deg", "canonical_lengths_from_measurements", "detect_sides",
        "fit_points", "measure_segments", "observed_joints", "synthesize_points",
    ],
    "retime": ["TimeWarp", "fit_warp", "resample_motion_at", "timing_evidence"],
    "prepare": ["PREP_VERSION", "PreparedSequence", "TIMINGS", "load_prepared", "prepare_dataset", "prepare_sequence"],
    "segments": ["BeatSegments", "FRAMES_PER_BEAT", "beat_segments"],
    "show": ["show_sequence"],
})
