"""Files out: AIST++ ``.npz``, BVH, and stick-figure videos."""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(__name__, submod_attrs={  # imported on first use
    "npz": ["load_npz", "motion_from_aist", "read_npz", "save_npz"],
    "bvh": ["BVH_EULER_ORDER", "save_bvh"],
    "video": ["POINT_EDGES", "mux_audio", "project", "render_motions", "render_strip"],
})
