"""The live performance: its config and pipeline, the scheduler, the control loop, the clocks, the
sinks (recorder, background, process) and offline dancing timed as live."""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(__name__, submod_attrs={  # imported on first use
    "timing": ["AnnouncedBeat", "BeatTiming", "lead_frames"],
    "clock": [
        "N_COUNTERS", "SlotWriter", "clock_main", "error_message", "run_clock", "set_realtime_priority",
        "wait_for_bell",
    ],
    "scheduler": ["Forecast", "POSES_PER_BEAT", "ScheduledPose", "Scheduler", "idle_pose", "schedule_offline"],
    "control_loop": [
        "ControlLoop", "ControlStats", "DEFAULT_REALTIME_PRIORITY", "LookAhead", "MAX_RATE_HZ", "clock_priority",
        "realtime_refusal", "wake_delay_s",
    ],
    "sinks": ["BackgroundSink", "LookAheadBuffer", "PoseSink", "look_ahead_ticks"],
    "recorder": ["Recorder"],
    "status": ["StatusLine"],
    "process_sink": ["ProcessSink", "pack_row", "row_length", "unpack_row"],
    "performance": [
        "BEAT_TIMES_COLUMNS", "BeatRecord", "FeatureHistory", "Performance", "PerformanceConfig",
        "PerformanceReport", "beat_times",
    ],
    "offline": ["dance_to_audio", "dance_to_beats"],
})
