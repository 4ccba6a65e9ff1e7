"""The import rules of docs/architecture.md hold on the source tree, and the checker catches a break."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
import import_rules as rules  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def test_the_source_tree_keeps_the_import_rules():
    assert rules.violations(REPO) == []


def _copy_tree(tmp_path: Path) -> Path:
    for pkg in rules.PACKAGES:
        shutil.copytree(REPO / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns("*.pyc", "__pycache__", "assets",
                                                                                  "urdf"))
    return tmp_path


def _append(path: Path, text: str) -> None:
    path.write_text(path.read_text() + "\n" + text + "\n")


@pytest.mark.parametrize("module, line, rule", [
    ("mdot_live/live/scheduler.py", "def _f():\n    from sim.sink import SimSink", "only mdot_live.commands and mdot_live.cli"),
    ("mdot_live/core/motion.py", "from mdot_live.live.scheduler import Scheduler", "mdot_live.core may import only core"),
    ("mdot_live/dance/generator.py", "from mdot_live.live.performance import PerformanceConfig", "mdot_live.dance may"),
    ("robot/retarget.py", "from mdot_live.beats.tracker import OnlineBeatTracker", "robot imports only mdot_live.core"),
    ("sim/play.py", "from training.data.ik import fit_points", "sim never imports training"),
    ("training/windows.py", "from mdot_live.commands.train import register", "training never imports the CLI"),
    ("mdot_live/audio/synth.py", "from mdot_live.cli import main", "the runtime never imports the CLI"),
])
def test_a_forbidden_import_is_found_and_named(tmp_path, module, line, rule):
    root = _copy_tree(tmp_path)
    assert rules.violations(root) == []
    _append(root / module, line)
    found = rules.violations(root)
    assert found and rule in found[0], found
    assert all(f.startswith("import loop:") for f in found[1:]), found  # an upward import may close a loop too
    assert found[0].startswith(module[:-3].replace("/", "."))


def test_a_loop_through_a_package_export_and_a_long_module_are_found(tmp_path):
    root = _copy_tree(tmp_path)
    # robot.kinematics <- robot.retarget already; the reverse edge closes a loop
    _append(root / "robot/kinematics.py", "def _g():\n    from robot.retarget import Retargeter")
    # a name taken from a package's lazy exports resolves to the module that defines it
    _append(root / "mdot_live/core/skeleton.py", "def _h():\n    from mdot_live.core import Motion")
    (root / "sim/huge.py").write_text("x = 1\n" * (rules.MAX_LINES + 1))
    found = rules.violations(root)
    assert any(f.startswith("import loop:") and "robot.kinematics" in f and "robot.retarget" in f for f in found), found
    assert any(f.startswith("import loop:") and "mdot_live.core.motion" in f and "mdot_live.core.skeleton" in f
               for f in found), found
    assert f"sim/huge.py: {rules.MAX_LINES + 1} lines (at most {rules.MAX_LINES})" in found
