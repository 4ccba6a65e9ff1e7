"""What a plain ``pip install .`` (a wheel) carries: the configs beside the packages, and where they are found."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from mdot_live.core.paths import INSTALLED_CONFIGS, REPO_ROOT, find_config_dir, project_file


def test_configs_found_in_an_install_prefix(tmp_path):
    """Without a source tree, ``configs/`` is the copy under an install prefix; with both, the source tree's."""
    no_tree = tmp_path / "site-packages"
    no_tree.mkdir()
    installed = tmp_path / "venv" / INSTALLED_CONFIGS
    (installed / "robots").mkdir(parents=True)
    assert find_config_dir(no_tree, prefixes=(str(tmp_path / "venv"),)) == installed
    assert find_config_dir(REPO_ROOT, prefixes=(str(tmp_path / "venv"),)) == REPO_ROOT / "configs"
    assert find_config_dir(no_tree, prefixes=()) == no_tree / "configs"  # missing: the error will name this


def test_project_file_maps_configs_paths():
    from mdot_live.core.paths import CONFIG_DIR

    assert project_file("configs/split.yaml") == CONFIG_DIR / "split.yaml"
    assert project_file("/abs/split.yaml") == Path("/abs/split.yaml")


def _runtime_asset_names() -> set[str]:
    """The files of ``mdot_live/assets`` the runtime loads: the shipped beat ensemble, the generator
    checkpoint, the style classifier and the live style recogniser (their default paths, as the code
    names them)."""
    from mdot_live.beats.activation import DEFAULT_BEAT_NETS
    from mdot_live.beats.style_recogniser import DEFAULT_STYLE_MODEL
    from mdot_live.dance.generator import DEFAULT_CHECKPOINT
    from training.evaluation.style_classifier import DEFAULT_PATH as STYLE_CLASSIFIER

    return {p.name for p in (*DEFAULT_BEAT_NETS, DEFAULT_CHECKPOINT, STYLE_CLASSIFIER, DEFAULT_STYLE_MODEL)}


def test_assets_hold_only_runtime_files_and_fold_nets_sit_with_the_benchmarks():
    """``package-data`` ships ``assets/*`` whole, so the folder holds only what the runtime loads; the
    fold networks the benchmarks read are in ``benchmarks/beat_nets``. The fast twin of the wheel check below."""
    from mdot_live.beats.activation import N_SHIPPED_NETS, SHIPPED_TAGS
    from mdot_live.core.paths import ASSET_DIR
    from training.train_beat_net import FOLD_NET_DIR, N_FOLDS, fold_net_name

    assert {p.name for p in ASSET_DIR.iterdir()} == _runtime_asset_names()
    folds = [fold_net_name(f, s, t) for f in range(N_FOLDS) for t in SHIPPED_TAGS for s in range(N_SHIPPED_NETS)]
    assert [n for n in folds if not (FOLD_NET_DIR / n).is_file()] == []
    assert FOLD_NET_DIR.relative_to(REPO_ROOT) == Path("benchmarks", "beat_nets")


@pytest.mark.slow
def test_wheel_carries_configs_checkpoint_and_urdf(tmp_path):
    """Build the wheel as ``pip install .`` does (isolated build, pyproject.toml's setuptools) and check
    it holds every file the CLI's defaults need. Built from a copy, so no ``build/`` lands in the tree."""
    src = tmp_path / "src"
    skip = shutil.ignore_patterns("__pycache__", "*.egg-info", "*.pyc")
    for name in ("mdot_live", "training", "robot", "sim", "configs"):
        shutil.copytree(REPO_ROOT / name, src / name, ignore=skip)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO_ROOT / name, src / name)
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(src)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    (wheel,) = tmp_path.glob("mdot_live-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    data = next(n.split("/")[0] for n in names if ".data/" in n)
    want = ["configs/split.yaml", *(str(p.relative_to(REPO_ROOT)) for p in sorted((REPO_ROOT / "configs").rglob("*.yaml")))]
    missing = [w for w in want if f"{data}/data/{INSTALLED_CONFIGS.parent}/{w}" not in names]
    assert not missing, f"configs missing from the wheel: {missing}"
    for f in ("mdot_live/assets/mdot_default.pt", "mdot_live/assets/style_classifier.pt"):
        assert f in names
    # every asset the runtime loads, and nothing else (no fold network: those stay in benchmarks/)
    assets = {n.removeprefix("mdot_live/assets/") for n in names if n.startswith("mdot_live/assets/")}
    assert assets == _runtime_asset_names()
    assert not any(("beat_net" in n and "fold" in n) or n.startswith("benchmarks/") for n in names)
    assert any(n.startswith("robot/urdf/") for n in names)
