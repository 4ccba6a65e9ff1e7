"""The dance: MDOT-Net's model, its checkpoint file, the generator and the posture guard."""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(__name__, submod_attrs={  # imported on first use
    "model": ["MDOTGenerator", "ModelConfig", "ModelState", "POSE_DIM", "heading_frame", "yaw_matrix"],
    "checkpoint": ["Checkpoint", "FORMAT_VERSION", "checkpoint_from_model", "load_checkpoint", "save_checkpoint"],
    "posture": ["DEFAULT_GROUNDING", "StylePosture", "foot_height_m", "root_tilt_deg", "stabilise_beat"],
    "generator": ["DEFAULT_CHECKPOINT", "GeneratedBeat", "Generator", "GeneratorState", "retime_beats"],
})
