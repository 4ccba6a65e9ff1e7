"""Evaluation (paper section 5): the metrics, the style classifier behind FID, the evaluation and its
report, checkpoint selection, and drift over a song."""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(__name__, submod_attrs={  # imported on first use
    "metrics": [
        "BEAT_ALIGN_SIGMA_S", "BEAT_TOLERANCE_S", "BeatMatch", "EVAL_FPS", "FootSkating", "beat_align_score",
        "beat_matching", "beat_matching_chance", "dance_beats", "foot_skating", "frechet_distance",
        "geometric_features", "joint_positions", "kinetic_features", "mean_joint_speed", "mean_pairwise_distance",
        "nearest_distance", "pfc_score", "resample_motion", "speed_accel_percentiles", "standardize",
    ],
    "style_classifier": [
        "CLIP_FRAMES", "ClassifierConfig", "DEFAULT_PATH", "STYLES", "StyleClassifier", "classifier_input",
        "load_style_classifier", "save_style_classifier", "train_style_classifier",
    ],
    "sequences": [
        "EvalSequence", "default_cache", "eval_sequence", "load_split", "load_split_sequences", "music_sequence",
        "raw_test_sequences", "read_beat_annotation", "sequence_motion", "sequence_positions", "swapped_music",
    ],
    "evaluate": [
        "CALIBRATIONS", "CLIP_LENGTHS", "Dance", "EvalConfig", "EvalResult", "calibration_dances", "evaluate",
        "fid_scores", "generate_dances", "ground_truth_dances", "reference_features", "spread_metrics", "table_rng",
    ],
    "report": ["PAPER", "PAPER_ROWS", "PROTOCOL_NOTES", "TABLE_STYLES", "paper_row_for", "write_report", "write_strip"],
    "drift": ["COURSE_S", "PARTS", "drift_table", "main", "pelvis_height_m"],
})
