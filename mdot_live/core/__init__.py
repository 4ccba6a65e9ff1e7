"""The core every stage shares: errors, paths, rotations, the SMPL skeleton, motions, option checks,
running a command, and the stop event."""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(__name__, submod_attrs={  # imported on first use
    "errors": ["AudioError", "BusError", "CheckpointError", "ConfigError", "DataError", "MdotError"],
    "paths": [
        "ASSET_DIR", "CONFIG_DIR", "PACKAGE_DIR", "REPO_ROOT", "cache_dir", "find_config_dir", "project_file",
        "shared_beat_dataset", "shared_dance_dataset",
    ],
    "rotations": [
        "axis_angle_to_matrix", "geodesic", "geodesic_cos_sin", "matrix_to_6d", "matrix_to_axis_angle",
        "matrix_to_quaternion", "quaternion_to_axis_angle", "quaternion_to_matrix", "rotation_between",
        "sixd_to_matrix", "slerp", "slerp_matrix",
    ],
    "skeleton": [
        "CANONICAL_BONE_LENGTHS_M", "JOINT_INDEX", "JOINT_NAMES", "MIRROR", "NUM_JOINTS", "PARENTS",
        "forward_kinematics", "offsets_from_lengths", "rest_offsets", "template_offsets",
    ],
    "motion": ["Motion", "POSE_ROW"],
    "checks": ["check_number", "check_output", "check_seed"],
    "entry": ["exit_code", "exit_now", "run_tool"],
    "shutdown": ["StopRequested", "check", "deferred", "request", "requested", "routed", "signal_name", "wait"],
})
