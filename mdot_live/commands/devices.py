"""``mdot devices``: the audio inputs and outputs PortAudio sees (for ``mdot perform --device N``)."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("devices", help="list audio input and output devices",
                              description=__doc__)
    p.set_defaults(func=run)


def device_table(sd) -> list[str]:
    """One line per device: index, default marks, direction and channels, default rate, name."""
    devices = sd.query_devices()
    default_in, default_out = (list(sd.default.device) + [-1, -1])[:2]
    lines = []
    for index, dev in enumerate(devices):
        kinds = []
        if dev["max_input_channels"] > 0:
            kinds.append(f"in {dev['max_input_channels']}ch")
        if dev["max_output_channels"] > 0:
            kinds.append(f"out {dev['max_output_channels']}ch")
        mark = ("<" if index == default_in else " ") + (">" if index == default_out else " ")
        lines.append(f"{mark} {index:3d}  {', '.join(kinds):16s} {dev['default_samplerate']:8.0f} Hz  {dev['name']}")
    return lines


def run(args: argparse.Namespace) -> int:
    from mdot_live.audio.sources import import_sounddevice

    sd = import_sounddevice()
    lines = device_table(sd)
    if not lines:
        print("no audio devices found (PortAudio sees none); `mdot perform` can still play files and the demo")
        return 0
    print("audio devices (< default input, > default output):")
    print("\n".join(lines))
    return 0
