"""The ``mdot`` entry point."""

from __future__ import annotations

import subprocess
import sys

from mdot_live.cli import build_parser, main


def test_help_lists_and_exits_cleanly(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_console_module_runs():
    out = subprocess.run([sys.executable, "-m", "mdot_live.cli", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and "mdot-live" in out.stdout


def test_every_command_has_a_handler():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name, p in sub.choices.items():
        assert p.get_default("func") is not None or p._subparsers is not None, name


def test_eval_names_a_bad_music_folder_or_checkpoint_before_loading_data(tmp_path, capsys):
    """No data exists here: the bad --music folder and the truncated checkpoint are what is named."""
    from mdot_live.core.paths import ASSET_DIR

    base = ["eval", "--data", str(tmp_path / "data"), "--cache", str(tmp_path / "cache"), "--out", str(tmp_path / "r")]
    assert main(base + ["--music", str(tmp_path / "no_songs")]) == 1
    err = capsys.readouterr().err
    assert "no_songs: --music folder not found" in err and "Traceback" not in err
    broken = tmp_path / "broken.pt"
    broken.write_bytes((ASSET_DIR / "mdot_default.pt").read_bytes()[:4096])
    assert main(base + ["--no-shipped", "--checkpoint", str(broken)]) == 1
    assert "broken.pt: truncated checkpoint" in capsys.readouterr().err


def test_an_unwritable_output_is_a_clean_error_naming_it(tmp_path, capsys):
    """An output folder that cannot be made (its parent is a file): exit 1 with the path, no traceback."""
    import soundfile as sf

    from mdot_live.audio.synth import synth_music

    music = synth_music(duration_s=3.0)
    song = tmp_path / "song.wav"
    sf.write(song, music.y, music.sr)
    (tmp_path / "afile").write_text("")
    out = tmp_path / "afile" / "sub" / "beats.txt"
    assert main(["beats", str(song), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("mdot beats: error: ") and "afile" in err


def test_python_m_tools_end_bad_input_with_one_line(tmp_path):
    """`python -m training.train` (and the other tools) name a missing config without a traceback."""
    out = subprocess.run([sys.executable, "-m", "training.train", "--config", str(tmp_path / "none.yaml")],
                         capture_output=True, text=True)
    assert out.returncode == 1
    assert out.stderr.strip() == f"python -m training.train: error: {tmp_path / 'none.yaml'}: no such training config"


def test_sigterm_stops_a_command_like_ctrl_c(tmp_path):
    """SIGTERM raises KeyboardInterrupt in the command, so its clean-up (outputs closed, recording
    written) runs and the exit is 130, as after Ctrl-C; the previous handler is restored afterwards."""
    import signal
    import time

    done = tmp_path / "cleaned_up"
    code = ("import signal, sys, time\n"
            "from mdot_live.core.entry import run_tool\n"
            "def tool(argv):\n"
            "    try:\n"
            "        print('ready', flush=True)\n"
            "        time.sleep(30)\n"
            "    finally:\n"
            f"        open({str(done)!r}, 'w').write('yes')\n"
            "rc = run_tool(tool, 'tool')\n"
            "assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL\n"
            "sys.exit(rc)\n")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    t0 = time.monotonic()
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=20)
    assert p.returncode == 130 and "tool: interrupted" in err, err
    assert done.read_text() == "yes" and time.monotonic() - t0 < 10
