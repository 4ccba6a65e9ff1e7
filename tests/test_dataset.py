"""The Tang et al. folder loader and every validation error, on folders the tests write."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mdot_live.core.errors import DataError
from training.data.dataset import (
    check_song_duration, danced_span_frames, danced_span_s, list_sequences, load_sequence, song_duration_s,
    style_of, write_sequence,
)


def _points(rng, n=30):
    return 100.0 * rng.normal(size=(n, 23, 3)) + np.array([0.0, 100.0, 0.0])


def _click(seconds: float, sr: int = 22050) -> np.ndarray:
    t = np.arange(int(seconds * sr)) / sr
    return (0.5 * np.sin(2 * np.pi * 880 * t) * (np.mod(t, 0.5) < 0.03)).astype(np.float32)


def test_load_sequence_with_audio(tmp_path, rng):
    pts = _points(rng)
    folder = write_sequence(tmp_path / "DANCE_R_3", pts, start_frame=10, end_frame=41, audio=_click(3.0))
    seq = load_sequence(folder)
    assert (seq.name, seq.style, seq.num_frames, seq.start_frame, seq.end_frame) == ("DANCE_R_3", "rumba", 30, 10, 41)
    assert np.allclose(seq.points_cm, pts, atol=2e-3)  # world = skeleton + center, 3 decimals
    assert seq.has_audio and seq.audio_path == folder / "audio.mp3"
    assert song_duration_s(seq.audio_path) == pytest.approx(3.0, abs=0.05)
    check_song_duration(seq, song_duration_s(seq.audio_path))  # 41 frames = 1.64 s < 3 s
    assert danced_span_frames(folder) == (10, 41)
    assert danced_span_s(folder) == (0.4, 1.64)  # 25 fps frames of the song


def test_motion_only_folder(tmp_path, rng):
    seq = load_sequence(write_sequence(tmp_path / "DANCE_C_9", _points(rng)))
    assert seq.style == "cha-cha" and not seq.has_audio and seq.audio_path is None


def test_list_sequences_sorted_and_ignores_other_folders(tmp_path, rng):
    for name in ("DANCE_W_10", "DANCE_W_2", "DANCE_C_1", "notes"):
        (tmp_path / name).mkdir()
    assert [p.name for p in list_sequences(tmp_path)] == ["DANCE_C_1", "DANCE_W_2", "DANCE_W_10"]
    with pytest.raises(DataError, match="no DANCE_"):
        list_sequences(tmp_path / "notes")
    with pytest.raises(DataError, match="not found"):
        list_sequences(tmp_path / "absent")


def test_style_from_name():
    assert [style_of(n) for n in ("DANCE_W_1", "DANCE_T_5", "DANCE_C_2", "DANCE_R_8")] == \
        ["waltz", "tango", "cha-cha", "rumba"]
    with pytest.raises(DataError, match="DANCE_X_1"):
        style_of("DANCE_X_1")


def _good(tmp_path, rng, name="DANCE_W_1"):
    return write_sequence(tmp_path / name, _points(rng))


def _edit_json(path, fn):
    data = json.loads(path.read_text())
    fn(data)
    path.write_text(json.dumps(data))


@pytest.mark.parametrize("missing", ["config.json", "skeletons.json"])
def test_missing_file_is_named(tmp_path, rng, missing):
    folder = _good(tmp_path, rng)
    (folder / missing).unlink()
    with pytest.raises(DataError, match=rf"{missing}: missing file"):
        load_sequence(folder)


@pytest.mark.parametrize("name", ["config.json", "skeletons.json"])
def test_malformed_json_is_named(tmp_path, rng, name):
    folder = _good(tmp_path, rng)
    (folder / name).write_text('{"length": 3, "center": [[1, 2')
    with pytest.raises(DataError, match=rf"{name}: malformed JSON"):
        load_sequence(folder)


@pytest.mark.parametrize("value", [float("nan"), float("inf"), float("-inf")])
def test_non_finite_values_are_named(tmp_path, rng, value):
    folder = _good(tmp_path, rng)
    _edit_json(folder / "skeletons.json", lambda d: d["skeletons"][4][7].__setitem__(1, value))
    with pytest.raises(DataError, match=r"skeletons.json: skeletons holds NaN or infinite values \(first at index \(4, 7, 1\)\)"):
        load_sequence(folder)
    folder2 = _good(tmp_path, rng, "DANCE_W_2")
    _edit_json(folder2 / "skeletons.json", lambda d: d["center"][0].__setitem__(0, value))
    with pytest.raises(DataError, match="center holds NaN"):
        load_sequence(folder2)


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.__setitem__("skeletons", [[[0.0, 0.0, 0.0]] * 22] * d["length"]), r"skeletons must have shape \(N, 23, 3\)"),
    (lambda d: d.__setitem__("center", [[0.0, 0.0]] * d["length"]), r"center must have shape \(N, 3\)"),
    (lambda d: d.__setitem__("length", d["length"] + 1), "disagrees"),
    (lambda d: d.__setitem__("skeletons", "many"), "skeletons is not a numeric array"),
    (lambda d: d.__setitem__("skeletons", [[[0.0, 0.0, 0.0]] * 23, [[0.0, 0.0]] * 23]), "skeletons is not a numeric array|must have shape"),
    (lambda d: d.pop("center"), "must be an object with length, center and skeletons"),
])
def test_wrong_shapes_are_named(tmp_path, rng, edit, message):
    folder = _good(tmp_path, rng)
    _edit_json(folder / "skeletons.json", edit)
    with pytest.raises(DataError, match=message) as info:
        load_sequence(folder)
    assert "skeletons.json" in str(info.value)


def test_zero_length_motion(tmp_path, rng):
    folder = _good(tmp_path, rng)
    (folder / "skeletons.json").write_text(json.dumps({"length": 0, "center": [], "skeletons": []}))
    with pytest.raises(DataError, match="skeletons.json: zero-length motion"):
        load_sequence(folder)


@pytest.mark.parametrize("cfg, message", [
    ({"start_position": 5}, "start_position and end_position"),
    ({"start_position": 50, "end_position": 20}, "empty or negative"),
    ({"start_position": 0.5, "end_position": 20}, "whole number"),
    ([1, 2], "must be an object"),
])
@pytest.mark.parametrize("read", [load_sequence, danced_span_frames, danced_span_s])
def test_bad_config(tmp_path, rng, cfg, message, read):
    folder = _good(tmp_path, rng)
    (folder / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(DataError, match=message) as info:
        read(folder)
    assert "config.json" in str(info.value)


def test_danced_span_of_missing_config_names_it(tmp_path):
    (tmp_path / "DANCE_W_2").mkdir()
    with pytest.raises(DataError, match=r"DANCE_W_2/config.json: missing file"):
        danced_span_s(tmp_path / "DANCE_W_2")


def test_song_shorter_than_span(tmp_path, rng):
    folder = write_sequence(tmp_path / "DANCE_T_1", _points(rng, 30), start_frame=40, end_frame=70, audio=_click(2.0))
    seq = load_sequence(folder)  # the span ends at 70 / 25 = 2.8 s, the song at 2.0 s
    with pytest.raises(DataError, match=r"audio.mp3: song is 2.0\d s long, shorter than the span end_position=70"):
        check_song_duration(seq, song_duration_s(seq.audio_path))


def test_unreadable_audio_is_named(tmp_path, rng):
    folder = _good(tmp_path, rng)
    (folder / "audio.mp3").write_bytes(b"not an mp3 at all")
    with pytest.raises(DataError, match="audio.mp3: cannot read audio"):
        song_duration_s(folder / "audio.mp3")


def test_shared_dataset_sequence_loads(dance_dataset):
    seq = load_sequence(dance_dataset / "DANCE_W_22")
    assert seq.style == "waltz" and seq.has_audio and seq.points_cm.shape == (1022, 23, 3)
    assert seq.num_frames < seq.end_frame - seq.start_frame  # the quirk docs/data.md describes


# ----------------------------------------------------------------------------------- download

def _zip_dataset(tmp_path, rng) -> bytes:
    import io
    import zipfile

    src = tmp_path / "src" / "dataset-master"
    write_sequence(src / "DANCE_W_1", _points(rng, 200))
    write_sequence(src / "DANCE_C_2", _points(rng, 150))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for p in sorted(src.rglob("*")):
            if p.is_file():
                zf.write(p, p.relative_to(src.parent))
    return buf.getvalue()


class _Server:
    """A local HTTP server that honours ``Range`` and cuts the first transfer short."""

    def __init__(self, payload: bytes, cut_first_at: int | None):
        import http.server
        import threading

        self.payload, self.cut, self.ranges = payload, cut_first_at, []
        outer = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def do_GET(self):
                rng_header = self.headers.get("Range")
                outer.ranges.append(rng_header)
                start = int(rng_header.split("=")[1].rstrip("-")) if rng_header else 0
                body = outer.payload[start:]
                self.send_response(206 if rng_header else 200)
                if rng_header:
                    self.send_header("Content-Range", f"bytes {start}-{len(outer.payload) - 1}/{len(outer.payload)}")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                if outer.cut is not None:
                    body, outer.cut = body[: outer.cut], None  # then drop the connection
                self.wfile.write(body)

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/dataset-master.zip"

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()


def test_download_resumes_over_http(tmp_path, rng):
    from training.data.download import download_dataset

    payload = _zip_dataset(tmp_path, rng)
    server = _Server(payload, cut_first_at=len(payload) // 3)
    try:
        with pytest.raises(DataError, match="run the command again to resume") as info:
            download_dataset(tmp_path / "dest", url=server.url, progress=False)
        assert server.url in str(info.value)
        part = tmp_path / "dest" / ".download" / "dataset-master.zip.part"
        assert part.stat().st_size == len(payload) // 3
        root = download_dataset(tmp_path / "dest", url=server.url, progress=False)
    finally:
        server.close()
    assert server.ranges == [None, f"bytes={len(payload) // 3}-"]
    assert root == tmp_path / "dest" / "dataset-master"
    assert [p.name for p in list_sequences(root)] == ["DANCE_C_2", "DANCE_W_1"]
    assert load_sequence(root / "DANCE_W_1").num_frames == 200
    assert not (tmp_path / "dest" / ".download").exists()


def test_download_from_file_url_resumes_and_checks_content(tmp_path, rng):
    from training.data.download import download_archive, download_dataset

    archive = tmp_path / "a.zip"
    archive.write_bytes(_zip_dataset(tmp_path, rng))
    url = archive.resolve().as_uri()
    part = tmp_path / "out" / "a.zip.part"
    part.parent.mkdir()
    part.write_bytes(archive.read_bytes()[:100])  # an earlier, interrupted attempt
    assert download_archive(url, tmp_path / "out" / "a.zip", progress=False).read_bytes() == archive.read_bytes()
    assert len(list_sequences(download_dataset(tmp_path / "d2", url=url, progress=False))) == 2
    from mdot_live.cli import main

    assert main(["data", "download", "--dest", str(tmp_path / "d5"), "--url", url]) == 0
    assert len(list_sequences(tmp_path / "d5" / "dataset-master")) == 2
    junk = tmp_path / "junk.zip"
    junk.write_bytes(b"this is not an archive")
    with pytest.raises(DataError, match="neither a zip nor a tar"):
        download_dataset(tmp_path / "d3", url=junk.resolve().as_uri(), progress=False)
    with pytest.raises(DataError, match="no such file"):
        download_dataset(tmp_path / "d4", url=(tmp_path / "absent.zip").resolve().as_uri(), progress=False)


def test_download_unreachable_server_names_the_url(tmp_path):
    from training.data.download import download_archive

    with pytest.raises(DataError, match=r"http://127.0.0.1:9/x.zip: download failed"):
        download_archive("http://127.0.0.1:9/x.zip", tmp_path / "x.zip", timeout_s=2, progress=False)
