"""The layout shows the architecture: the command line is khr3hv.cli, one
module per command, and no library module holds or imports any of it; no
module imports another's private names, and the imports form no cycle (lazy
imports inside functions included)."""

import ast
from pathlib import Path

REPO = Path(__file__).parents[1]
# the folders that install as khr3hv, khr3hv.controllers, khr3hv.terrains
ROOTS = {
    "khr3hv": "khr3hv",
    "khr3hv.controllers": "controllers",
    "khr3hv.terrains": "terrains",
}
# the command line: its package and `python -m khr3hv`
CLI = "khr3hv.cli"
# the modules of khr3hv/cli/ that are no command
CLI_SHARED = {"__init__", "files"}


def _in_cli(m: str) -> bool:
    return m == CLI or m.startswith(CLI + ".") or m == "khr3hv.__main__"


def _modules() -> dict[str, Path]:
    out = {}
    for pkg, folder in ROOTS.items():
        for f in (REPO / folder).rglob("*.py"):
            parts = [p for p in f.relative_to(REPO / folder).with_suffix("").parts]
            parts = [p for p in parts if p != "__init__"]
            out[".".join([pkg, *parts])] = f
    return out


def _imports(name: str, path: Path, mods: dict) -> list[tuple[str, str | None]]:
    """(module imported, name taken from it or None) for every import."""
    pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, None) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                base = ".".join(up + ([base] if base else []))
            for a in node.names:
                if f"{base}.{a.name}" in mods:
                    out.append((f"{base}.{a.name}", None))
                else:
                    out.append((base, a.name))
    return out


def _own(target: str, mods: dict) -> str | None:
    while target and target not in mods:
        target = target.rpartition(".")[0]
    return target or None


def test_no_import_cycles():
    mods = _modules()
    edges = {m: set() for m in mods}
    for m, f in mods.items():
        for target, _ in _imports(m, f, mods):
            t = _own(target, mods)
            # a package's __init__ re-exports its submodules: not a dependency
            if t and t != m and not m.startswith(t + "."):
                edges[m].add(t)
    seen, stack, cycles = set(), [], []

    def visit(v):
        if v in stack:
            cycles.append(stack[stack.index(v) :] + [v])
            return
        if v in seen:
            return
        seen.add(v)
        stack.append(v)
        for w in sorted(edges[v]):
            visit(w)
        stack.pop()

    for v in sorted(mods):
        visit(v)
    assert cycles == []


def test_library_modules_hold_no_command_line():
    mods = _modules()
    for m, f in mods.items():
        if _in_cli(m):
            continue
        names = {t for t, _ in _imports(m, f, mods)}
        assert "argparse" not in names, m


def test_no_library_module_imports_the_command_line():
    mods = _modules()
    bad = []
    for m, f in mods.items():
        if _in_cli(m):
            continue
        for target, _ in _imports(m, f, mods):
            owner = _own(target, mods) or ""
            if owner == CLI or owner.startswith(CLI + "."):
                bad.append(f"{m} imports {target}")
    assert bad == []


def test_no_library_module_speaks_for_a_command():
    """`khr3hv CMD: ...` lines are the command line's: a library module
    returns, raises or warns, and the command prints."""
    bad = []
    for m, f in _modules().items():
        if _in_cli(m):
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                text = node.value
            elif isinstance(node, ast.JoinedStr) and node.values:
                first = node.values[0]
                text = first.value if isinstance(first, ast.Constant) else ""
            else:
                continue
            if text.startswith("khr3hv ") and ":" in text.split()[1]:
                bad.append(f"{m}:{node.lineno}: {text[:40]!r}")
    assert bad == []


def test_no_private_name_imported_across_modules():
    mods = _modules()
    bad = []
    for m, f in mods.items():
        for target, name in _imports(m, f, mods):
            owner = _own(target, mods)
            if owner is None or owner == m:
                continue
            private_module = any(p.startswith("_") for p in owner.split(".")[1:])
            # a package may use its own private submodules (terrains._base)
            inside = (
                m.rpartition(".")[0] == owner.rpartition(".")[0]
                or m == (owner.rpartition(".")[0])
            )
            if name and name.startswith("_") and not name.startswith("__"):
                bad.append(f"{m} imports {name} from {owner}")
            elif private_module and not inside and owner != "khr3hv._native":
                bad.append(f"{m} imports private module {owner}")
    assert bad == []


def test_one_module_per_command():
    """`khr3hv CMD` is khr3hv/cli/CMD.py (sweep-plot: sweep_plot.py), which
    declares its help and arguments and handles it; every other module there
    is shared."""
    import argparse
    import importlib

    from khr3hv import cli

    parser = cli.build_parser()
    for name in cli.COMMANDS:
        assert name.startswith(CLI + "."), name
        mod = importlib.import_module(name)
        assert mod.HELP and mod.DESCRIPTION and callable(mod.handle), name
        p = argparse.ArgumentParser()
        mod.register(p)  # adds arguments only: no subcommands, no handler
        assert p.get_default("func") is None, name
        cmd = parser.commands[cli.command_name(name)]
        assert cmd.get_default("func") is mod.handle, name
    assert sorted(parser.commands) == sorted(map(cli.command_name, cli.COMMANDS))
    files = {f.stem for f in (REPO / "khr3hv" / "cli").glob("*.py")} - CLI_SHARED
    assert {n.removeprefix(CLI + ".") for n in cli.COMMANDS} == files
    assert list((REPO / "khr3hv").glob("*_cmd.py")) == []


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def test_scripts_use_only_the_public_api():
    """Scripts under scripts/ show how the package is used: no private module
    or name imported, or reached through an imported module
    (`controllers._gait`)."""
    files = sorted((REPO / "scripts").rglob("*.py"))
    assert len(files) > 10
    bad = []
    for f in files:
        tree = ast.parse(f.read_text())
        imported = set()  # the names imports bind in the script
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if any(map(_private, a.name.split("."))):
                        bad.append(f"{f.name}:{node.lineno}: import {a.name}")
                    imported.add(a.asname or a.name.split(".")[0])
            elif isinstance(node, ast.ImportFrom):
                names = [a.name for a in node.names]
                if any(map(_private, (node.module or "").split("."))) or any(
                    map(_private, names)
                ):
                    bad.append(f"{f.name}:{node.lineno}: from {node.module} {names}")
                imported.update(a.asname or a.name for a in node.names)
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and _private(node.attr):
                root = node.value
                while isinstance(root, ast.Attribute):
                    root = root.value
                if isinstance(root, ast.Name) and root.id in imported:
                    bad.append(f"{f.name}:{node.lineno}: {ast.unparse(node)}")
    assert bad == []
