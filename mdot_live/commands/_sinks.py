"""The outputs a command wires into a performance: the simulator and the robot (as sinks, in this
process or their own), and the video of a recording afterwards.

Only the CLI imports ``robot`` and ``sim`` (docs/architecture.md's import rules); the live
pipeline is handed the sinks built here.

- :func:`open_sim_sink` / :func:`open_robot_sink`: ``sim.sink.SimSink`` and ``robot.sink.RobotSink``
  built from a profile name, port and options.
- :func:`open_sim_process` / :func:`open_robot_process`: the same in their own process
  (:class:`mdot_live.live.process_sink.ProcessSink`), off the live process's GIL and heap.
- :func:`render_recording`: the simulated robot from the simulator's trace beside the SMPL figure
  (:mod:`sim.video`) when there is a trace, else the stick figure (:mod:`mdot_live.export.video`).
"""

from __future__ import annotations

from pathlib import Path

from mdot_live.core.errors import MdotError
from mdot_live.core.motion import Motion
from mdot_live.live.process_sink import ProcessSink

__all__ = ["open_robot_process", "open_robot_sink", "open_sim_process", "open_sim_sink", "render_recording"]


def open_sim_sink(*, profile: str = "op3", gui: bool = False, video_path: str | Path | None = None,
                  rate_hz: float = 50.0, trace_path: str | Path | None = None, mode: str,
                  preview_s: float | None = None):
    """The pybullet simulator behind the virtual Dynamixel bus (``sim.sink.SimSink``).

    ``trace_path``: the simulator's per-tick trace (``.npz``, ``sim.trace``) is written there on
    close, for :func:`render_recording`'s robot video. ``preview_s``: ``dance`` mode's look-ahead
    (``robot.retarget.PREVIEW_S`` when None; the other modes ask for none).
    """
    try:
        from sim.sink import SimSink
    except ImportError as exc:
        raise MdotError(f"the simulator output is not available ({exc})") from exc
    return SimSink(profile=profile, gui=gui, video_path=video_path, control_rate_hz=rate_hz, trace=trace_path,
                   mode=mode, preview_s=preview_s)


def _look_ahead_s(mode: str, preview_s: float | None) -> float:
    """What a robot sink in ``mode`` asks of the control loop (``robot.retarget.look_ahead_s``)."""
    from robot.retarget import look_ahead_s

    return look_ahead_s(mode, preview_s)


def open_sim_process(*, profile: str = "op3", gui: bool = False, video_path: str | Path | None = None,
                     rate_hz: float = 50.0, clocked: bool = False, trace_path: str | Path | None = None,
                     mode: str, preview_s: float | None = None):
    """The simulator of :func:`open_sim_sink` built and driven in its own process.

    Returns a :class:`mdot_live.live.process_sink.ProcessSink` (``sent``, ``skipped``): newest pose
    first, or with ``clocked`` handed over at its time by a clock process (the control loop queues
    the poses ahead); the simulator's errors surface in this process as :class:`MdotError` naming it.
    In ``dance`` mode the look-ahead poses travel with each pose.
    """
    return ProcessSink(open_sim_sink, {"profile": str(profile), "gui": bool(gui),
                                       "video_path": None if video_path is None else str(video_path),
                                       "rate_hz": float(rate_hz),
                                       "trace_path": None if trace_path is None else str(trace_path),
                                       "mode": str(mode), "preview_s": preview_s},
                       name="simulator", clocked=clocked, look_ahead_s=_look_ahead_s(mode, preview_s),
                       rate_hz=rate_hz)


def open_robot_sink(*, profile: str = "op3", port: str | None = None, rate_hz: float = 50.0, mode: str,
                    preview_s: float | None = None):
    """The real robot on a serial port (``robot.sink.RobotSink``), poses retargeted to servos in
    ``mode`` (:mod:`robot.retarget`; ``preview_s``: as :func:`open_sim_sink`)."""
    try:
        from robot.sink import RobotSink
    except ImportError as exc:
        raise MdotError(f"the robot output is not available ({exc})") from exc
    return RobotSink(profile=profile, port=port, control_rate_hz=rate_hz, mode=mode, preview_s=preview_s)


def open_robot_process(*, profile: str = "op3", port: str | None = None, rate_hz: float = 50.0,
                       mode: str, preview_s: float | None = None):
    """The robot of :func:`open_robot_sink` in its own process, fed on time by a clock process (a
    clocked :class:`mdot_live.live.process_sink.ProcessSink`): the control loop queues each pose ahead
    and it reaches the robot's process at its time; a robot process whose live process vanished
    eases the robot to rest and turns the torque off. In ``dance`` mode the look-ahead poses
    travel with each pose."""
    return ProcessSink(open_robot_sink, {"profile": str(profile), "port": None if port is None else str(port),
                                         "rate_hz": float(rate_hz), "mode": str(mode), "preview_s": preview_s},
                       name="robot", clocked=True, holds_hardware=True, look_ahead_s=_look_ahead_s(mode, preview_s),
                       rate_hz=rate_hz)


def render_recording(motion: Motion, video_path: str | Path, *, audio_path: str | Path | None = None,
                     title: str | None = None, robot_trace: str | Path | None = None) -> Path:
    """Video (``.mp4`` or ``.gif``) of a recorded motion, music muxed in when given.

    With ``robot_trace`` (the simulator's trace of the same performance, ``sim.trace``): the
    simulated robot, large, from a camera following it, with the SMPL figure of ``motion`` beside
    it (:func:`sim.video.render_trace_video`, 960 x 360). Without: the stick figure
    (:func:`mdot_live.export.video.render_motions`). Rendered afterwards, never during the performance.
    """
    if robot_trace is not None:
        try:
            from sim.video import render_trace_video
        except ImportError as exc:
            raise MdotError(f"the robot video is not available ({exc})") from exc
        return render_trace_video(video_path, robot_trace, motion=motion, audio_path=audio_path, title=title)
    from mdot_live.export.video import render_motions

    return render_motions(video_path, [motion], [title] if title else None, audio_path=audio_path)
