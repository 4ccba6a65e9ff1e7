"""``mdot data download``: fetch the public Tang et al. dataset repository as one archive.

The archive is streamed into ``<dest>/.download/<name>.part`` with a progress bar; an interrupted
download resumes from the bytes already there (HTTP ``Range``; a server that ignores it makes the
download start over). When complete it is renamed, unpacked (zip or tar) into ``dest`` and checked
to hold ``DANCE_*`` folders. ``file://`` URLs work the same way (used by the tests).
"""

from __future__ import annotations

import http.client
import shutil
import tarfile
import urllib.error
import urllib.parse
import urllib.request
import zipfile
from pathlib import Path

from mdot_live.core.errors import DataError

__all__ = ["DEFAULT_URL", "download_archive", "download_dataset", "find_dataset_root"]

DEFAULT_URL = "https://github.com/Music-to-dance-motion-synthesis/dataset/archive/refs/heads/master.zip"
"""The dataset repository (Tang, Jia & Mao, ACM MM 2018) as GitHub's zip of its default branch."""
_CHUNK = 1 << 16


def _archive_name(url: str) -> str:
    name = Path(urllib.parse.urlparse(url).path).name or "dataset.zip"
    return name if name.endswith((".zip", ".tar.gz", ".tgz", ".tar")) else name + ".zip"


def download_archive(url: str, dest_file: str | Path, *, timeout_s: float = 60.0, progress: bool = True) -> Path:
    """Download ``url`` to ``dest_file``, resuming ``dest_file.part`` if present.

    Raises
    ------
    DataError
        Naming the URL when the server cannot be reached, answers with an error, or the transfer
        breaks off (the partial file is kept for the next attempt).
    """
    from tqdm import tqdm

    dest_file = Path(dest_file)
    dest_file.parent.mkdir(parents=True, exist_ok=True)
    part = dest_file.with_name(dest_file.name + ".part")
    have = part.stat().st_size if part.is_file() else 0
    parsed = urllib.parse.urlparse(url)
    try:
        if parsed.scheme == "file":
            src = Path(urllib.request.url2pathname(parsed.path))
            if not src.is_file():
                raise DataError(f"{url}: no such file")
            total = src.stat().st_size
            have = have if have <= total else 0
            fin = open(src, "rb")
            fin.seek(have)
            mode = "ab" if have else "wb"
        else:
            req = urllib.request.Request(url, headers={"User-Agent": "mdot-live"})
            if have:
                req.add_header("Range", f"bytes={have}-")
            try:
                fin = urllib.request.urlopen(req, timeout=timeout_s)
            except urllib.error.HTTPError as exc:
                if exc.code == 416 and have:  # already complete
                    part.replace(dest_file)
                    return dest_file
                raise
            resumed = getattr(fin, "status", 200) == 206
            if have and not resumed:
                have = 0  # the server ignored the Range request: start over
            length = fin.headers.get("Content-Length")
            total = have + int(length) if length is not None else None
            mode = "ab" if have else "wb"
        with fin, open(part, mode) as fout, tqdm(total=total, initial=have, unit="B", unit_scale=True,
                                                 desc=dest_file.name, disable=not progress) as bar:
            got = have
            while True:
                chunk = fin.read(_CHUNK)
                if not chunk:
                    break
                fout.write(chunk)
                got += len(chunk)
                bar.update(len(chunk))
        if total is not None and got < total:
            raise DataError(f"{url}: transfer ended at {got} of {total} bytes; run the command again to resume")
    except DataError:
        raise
    except (urllib.error.URLError, http.client.HTTPException, OSError, ValueError) as exc:
        kept = part.stat().st_size if part.is_file() else 0
        raise DataError(f"{url}: download failed ({type(exc).__name__}: {exc}); "
                        f"{kept} bytes kept in {part}, run the command again to resume") from exc
    part.replace(dest_file)
    return dest_file


def find_dataset_root(folder: str | Path) -> Path:
    """The folder at or below ``folder`` that holds the ``DANCE_*`` sequence folders."""
    folder = Path(folder)
    if any(p.is_dir() for p in folder.glob("DANCE_*")):
        return folder
    for sub in sorted(folder.rglob("DANCE_*")):
        if sub.is_dir():
            return sub.parent
    raise DataError(f"{folder}: no DANCE_* folders found after unpacking")


def download_dataset(dest: str | Path, *, url: str = DEFAULT_URL, progress: bool = True) -> Path:
    """Fetch and unpack the dataset into ``dest``; returns the folder holding ``DANCE_*``."""
    dest = Path(dest)
    archive = download_archive(url, dest / ".download" / _archive_name(url), progress=progress)
    try:
        if zipfile.is_zipfile(archive):
            with zipfile.ZipFile(archive) as zf:
                zf.extractall(dest)
        elif tarfile.is_tarfile(archive):
            with tarfile.open(archive) as tf:
                tf.extractall(dest, filter="data")
        else:
            raise DataError(f"{archive}: downloaded file is neither a zip nor a tar archive")
    except (zipfile.BadZipFile, tarfile.TarError, OSError) as exc:
        raise DataError(f"{archive}: cannot unpack ({exc}); delete it and download again") from exc
    root = find_dataset_root(dest)
    shutil.rmtree(dest / ".download", ignore_errors=True)
    return root
