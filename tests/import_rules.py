"""The project's import rules (docs/architecture.md), checked by an AST scan of the source tree.

Every import counts, those inside functions included: a lazy import still ties two files together.
:func:`violations` returns one line per broken rule, naming the file, the line and the import.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

PACKAGES = ("mdot_live", "training", "robot", "sim")
MAX_LINES = 600

#: mdot_live's stages, lowest first: a module imports only its own stage and those below it.
#: ``export`` writes files from the core's motions; ``live`` may use it (the recorder).
LAYERS = {"core": 0, "export": 1, "audio": 1, "beats": 2, "dance": 3, "live": 4}
LAYER_ALLOWS = {
    "core": {"core"},
    "export": {"core", "export"},
    "audio": {"core", "audio"},
    "beats": {"core", "audio", "beats"},
    "dance": {"core", "audio", "beats", "dance"},
    "live": {"core", "audio", "beats", "dance", "live", "export"},
}


@dataclass(frozen=True)
class Import:
    source: str   # importing module, dotted
    target: str   # imported module, dotted (resolved to a file of the tree)
    line: int


def module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def source_files(root: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` file of the project's packages under ``root``."""
    files = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            files[module_name(root, path)] = path
    return files


def _lazy_exports(tree: ast.Module) -> dict[str, str]:
    """A package ``__init__``'s ``lazy_loader.attach(..., submod_attrs={module: [names]})``: name -> module."""
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == "submod_attrs" and isinstance(node.value, ast.Dict):
            for key, value in zip(node.value.keys, node.value.values):
                for name in ast.literal_eval(value):
                    out[name] = ast.literal_eval(key)
    return out


def imports(root: Path) -> list[Import]:
    """Every import between the project's own modules, resolved to the module files it loads."""
    files = source_files(root)
    trees = {name: ast.parse(path.read_text(), str(path)) for name, path in files.items()}
    lazy = {name: _lazy_exports(tree) for name, tree in trees.items() if files[name].name == "__init__.py"}
    found = []
    for name, tree in trees.items():
        is_package = files[name].name == "__init__.py"
        for node in ast.walk(tree):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parent = name.split(".") if is_package else name.split(".")[:-1]
                    parent = parent[: len(parent) - (node.level - 1)]
                    base = ".".join(parent + ([base] if base else []))
                for alias in node.names:
                    sub = f"{base}.{alias.name}"
                    if sub in files:
                        targets.append(sub)
                    elif base in lazy and alias.name in lazy[base]:
                        targets.append(f"{base}.{lazy[base][alias.name]}")
                    else:
                        targets.append(base)
            for t in targets:
                while t and t not in files:  # `import a.b.c` of a name inside a module: its file
                    t = t.rpartition(".")[0]
                if t and t != name and t.split(".")[0] in PACKAGES:
                    found.append(Import(name, t, node.lineno))
    return found


def _stage(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if parts[0] == "mdot_live" and len(parts) > 2 and parts[1] in LAYERS else None


def rule_violations(found: list[Import]) -> list[str]:
    """The import rules, one line per import that breaks one."""
    out = []
    for imp in found:
        src, dst = imp.source, imp.target
        top_src, top_dst = src.split(".")[0], dst.split(".")[0]
        where = f"{src} (line {imp.line}) imports {dst}"
        cli_side = src == "mdot_live.cli" or src.startswith("mdot_live.commands")
        if top_src == "mdot_live" and not cli_side and top_dst in ("training", "robot", "sim"):
            out.append(f"{where}: only mdot_live.commands and mdot_live.cli may import {top_dst}")
        if top_src == "mdot_live" and not cli_side and (dst == "mdot_live.cli" or dst.startswith("mdot_live.commands")):
            out.append(f"{where}: the runtime never imports the CLI")
        stage_src, stage_dst = _stage(src), _stage(dst)
        if stage_src and top_dst == "mdot_live" and stage_dst and stage_dst not in LAYER_ALLOWS[stage_src]:
            out.append(f"{where}: mdot_live.{stage_src} may import only {', '.join(sorted(LAYER_ALLOWS[stage_src]))}")
        if top_src == "robot" and top_dst == "mdot_live" and stage_dst != "core" and dst != "mdot_live.live.sinks":
            out.append(f"{where}: robot imports only mdot_live.core (and the sink protocol, mdot_live.live.sinks)")
        if top_src == "robot" and top_dst in ("training", "sim"):
            out.append(f"{where}: robot never imports {top_dst}")
        if top_src == "sim" and top_dst == "training":
            out.append(f"{where}: sim never imports training")
        if top_src == "sim" and top_dst == "mdot_live" and stage_dst not in ("core", "export") \
                and dst != "mdot_live.live.sinks":
            out.append(f"{where}: sim imports only robot, mdot_live.core and mdot_live.export")
        if top_src == "training" and (dst == "mdot_live.cli" or dst.startswith("mdot_live.commands")):
            out.append(f"{where}: training never imports the CLI")
        if top_src == "training" and top_dst in ("robot", "sim"):
            out.append(f"{where}: training never imports {top_dst}")
    return out


def cycles(found: list[Import]) -> list[list[str]]:
    """The import loops between files: each strongly connected set of two or more modules (Tarjan)."""
    graph: dict[str, set[str]] = {}
    for imp in found:
        graph.setdefault(imp.source, set()).add(imp.target)
        graph.setdefault(imp.target, set())
    index, low, stack, on_stack, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def long_modules(root: Path, max_lines: int = MAX_LINES) -> list[str]:
    out = []
    for name, path in source_files(root).items():
        n = len(path.read_text().splitlines())
        if n > max_lines:
            out.append(f"{path.relative_to(root)}: {n} lines (at most {max_lines})")
    return out


def violations(root: Path) -> list[str]:
    """Every broken rule under ``root`` (the repository root), one line each."""
    found = imports(root)
    return (list(dict.fromkeys(rule_violations(found))) + [f"import loop: {' <-> '.join(c)}" for c in cycles(found)]
            + long_modules(root))
