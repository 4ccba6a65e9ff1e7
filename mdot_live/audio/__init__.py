"""Audio in: sources (microphone, file, array), the demo synthesiser, and the causal features."""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(__name__, submod_attrs={  # imported on first use
    "features": ["FeatureConfig", "StreamingFeatures", "beat_features", "extract_features", "load_audio", "mfcc_basis"],
    "sources": [
        "ArraySource", "AudioSource", "MicSource", "SourceStats", "file_source", "import_sounddevice",
        "output_device_available",
    ],
    "synth": [
        "DEMO_DEFAULT_STYLE", "DEMO_MUSIC", "SynthMusic", "beat_grid", "click_track", "demo_music", "synth_music",
    ],
})
