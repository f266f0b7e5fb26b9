"""Every ```python block of README.md and docs/*.md runs as written: each in
its own interpreter, in an empty temporary directory. A block whose first
line is `# not run: <reason>` is a deliberate fragment and is skipped."""

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from _site import install_project

ROOT = Path(__file__).parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SKIP_MARKER = "# not run:"


def python_blocks(path: Path) -> list[tuple[int, str]]:
    """(line of the opening fence, code) of each ```python block."""
    out, code, start = [], None, 0
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if code is None:
            if re.fullmatch(r"```python\s*", line):
                code, start = [], n
        elif line.strip() == "```":
            out.append((start, "\n".join(code) + "\n"))
            code = None
        else:
            code.append(line)
    assert code is None, f"{path.name}: unclosed block from line {start}"
    return out


BLOCKS = [
    (str(p.relative_to(ROOT)), n, code) for p in DOCS for n, code in python_blocks(p)
]


def _params():
    for name, n, code in BLOCKS:
        yield pytest.param(name, n, code, id=f"{name}:{n}")


def test_blocks_are_found_and_markers_rare():
    names = {name for name, _, _ in BLOCKS}
    assert {"docs/sensor.md", "docs/terrains.md", "docs/envs.md"} <= names
    sensor = [c for name, _, c in BLOCKS if name == "docs/sensor.md"]
    assert any("import mujoco.batch" in c for c in sensor)
    skipped = [b for b in BLOCKS if b[2].startswith(SKIP_MARKER)]
    assert len(skipped) <= max(2, len(BLOCKS) // 5), skipped
    for name in names:  # a page of fragments only would run nothing
        assert any(n == name and not c.startswith(SKIP_MARKER) for n, _, c in BLOCKS)


def test_python_blocks_extracts_fences(tmp_path):
    md = tmp_path / "x.md"
    md.write_text(
        "text\n```python\na = 1\n\nb = 2\n```\n```sh\nls\n```\n"
        "```python\nprint(a)\n```\n"
    )
    assert python_blocks(md) == [(2, "a = 1\n\nb = 2\n"), (10, "print(a)\n")]


@pytest.mark.slow
@pytest.mark.parametrize("name, line, code", list(_params()))
def test_doc_block_runs(name, line, code, tmp_path):
    if code.startswith(SKIP_MARKER):
        pytest.skip(code.splitlines()[0][len(SKIP_MARKER) :].strip())
    script = tmp_path / "snippet.py"
    script.write_text(code)
    env = {**os.environ, "MPLBACKEND": "Agg"}
    r = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, f"{name} line {line}:\n{code}\n{r.stderr[-3000:]}"


def test_the_plugin_readme_example_runs(tmp_path):
    """khr3hv/_plugin/README.md: its MJCF saved as film.xml, then its Python
    block, which must print the loaded film's force and voltage."""
    page = ROOT / "khr3hv" / "_plugin" / "README.md"
    text = page.read_text()
    xml = text.split("```xml\n", 1)[1].split("```", 1)[0]
    (tmp_path / "film.xml").write_text(xml)
    [(_, code)] = python_blocks(page)
    cmd = [sys.executable, "-c", code]
    out = subprocess.check_output(cmd, cwd=tmp_path, text=True)
    f, *_, v_out = (float(x) for x in out.strip("[] \n").split())
    assert f == pytest.approx(0.7 * 9.81, rel=2e-3) and v_out == pytest.approx(
        0.603, abs=1e-3
    )


# --- shell snippets -------------------------------------------------------
# Every shell block (``` without a language or sh/bash/console/shell, and
# 4-space indented blocks) that runs `khr3hv`, `rerun` or `.venv/bin/python
# scripts/...` runs as written: the blocks of one document in order, in one
# temporary directory holding a copy of examples/. A `$ ` transcript whose
# next line is `khr3hv CMD: error: ...` expects that line on stderr and
# exit status 2 (docs/cli.md: every error is one line and status 2).
# Script commands are checked with --help only.

SHELL_LANGS = {"", "sh", "bash", "console", "shell"}
COMMAND = re.compile(
    r"(?:\$ )?(?:\w+=\S* )*(?:\.venv/bin/)?(khr3hv|rerun|python3? scripts/)"
)
ERROR_LINE = re.compile(r"khr3hv [\w-]+: error: ")
# (pattern on the command line, reason): the first match skips the command.
SKIPS = [
    (r"(^|/)(python3? -m venv|pip install|pytest)\b", "install (test_package.py)"),
    (r"^(\w+=\S* )*(rerun|Xvfb|sleep|import) |khr3hv view", "needs a display"),
    (r"^khr3hv record\b", "needs a serial port"),
    (r"--backend ray .*--address", "needs a Ray cluster"),
    (r"(^| )(\[|[A-Z][A-Z_]+(\.\w+)?( |$))|\|", "synopsis with placeholders"),
]
# Commands of more than a few minutes (exact lines); .ci/run runs the quick
# reproduction after the suite.
LONG: set[str] = {
    "khr3hv reproduce --out runs/paper",
    "khr3hv reproduce --quick --out runs/quick",
    "khr3hv sweep examples/reflex_controller/vs_table2.toml --out runs/vs-table2",
}
# `pip install ./examples/PKG` (docs/controllers.md): installed for the
# document's later commands into a site directory on their PYTHONPATH
EXAMPLE_INSTALL = re.compile(r"(\S*/)?pip install \./examples/(\w+)$")


def shell_blocks(path: Path) -> list[tuple[int, list[str]]]:
    """(line, lines) of each shell block that runs one of COMMAND."""
    lines = path.read_text().splitlines()
    out, fence, start, code = [], None, 0, []
    for n, line in enumerate(lines, 1):
        if fence is None:
            m = re.fullmatch(r"```\s*(\w*)\s*", line)
            if m:
                fence, start, code = m.group(1), n, []
            elif (
                line.startswith("    ")
                and line.strip()
                and (n == 1 or not lines[n - 2].strip())
            ):
                block = [line[4:]]
                for nxt in lines[n:]:
                    if not nxt.startswith("    ") or not nxt.strip():
                        break
                    block.append(nxt[4:])
                out.append((n, block))
        elif line.strip() == "```":
            if fence in SHELL_LANGS:
                out.append((start, code))
            fence = None
        else:
            code.append(line)
    assert fence is None, f"{path.name}: unclosed block from line {start}"
    return [
        (n, b)
        for n, b in out
        if any(COMMAND.match(y.strip()) for x in b for y in x.split("&&"))
    ]


def shell_commands(lines: list[str]) -> list[tuple[str, str | None]]:
    """(command, expected stderr line or None) in order: comments and blank
    lines dropped, `\\` continuations joined, `a && b` split; in a `$ `
    transcript only the `$ ` lines are commands."""
    transcript = any(x.startswith("$ ") for x in lines)
    out: list[tuple[str, str | None]] = []
    joined: list[str] = []
    for x in lines:
        if joined and joined[-1].endswith("\\"):
            joined[-1] = joined[-1][:-1].rstrip() + " " + x.strip()
        else:
            joined.append(x.rstrip())
    for i, x in enumerate(joined):
        if transcript:
            if not x.startswith("$ "):
                continue
            x = x[2:]
        x = x.strip()
        if not x or x.startswith("#"):
            continue
        nxt = joined[i + 1] if transcript and i + 1 < len(joined) else ""
        expect = nxt if ERROR_LINE.match(nxt) else None
        for part in x.split(" && "):
            out.append((part.strip(), expect))
    return out


def skip_reason(cmd: str) -> str | None:
    if EXAMPLE_INSTALL.match(cmd):
        return None
    if re.sub(r"^\S*/khr3hv ", "khr3hv ", cmd) in LONG:  # .venv/bin/khr3hv too
        return "long"
    for pattern, reason in SKIPS:
        if re.search(pattern, cmd):
            return reason
    return None


SHELL = {
    str(p.relative_to(ROOT)): [
        (n, c, e) for n, b in shell_blocks(p) for c, e in shell_commands(b)
    ]
    for p in DOCS
}
SHELL = {name: cmds for name, cmds in SHELL.items() if cmds}
# Pages whose every command is LONG, and the one .ci/run runs after the suite
RUN_BY_CI = {"docs/paper.md": "khr3hv reproduce --quick"}


def test_shell_blocks_extracts_fences_and_indented_blocks(tmp_path):
    md = tmp_path / "x.md"
    md.write_text(
        "```sh\nkhr3hv run   # c\n# comment\nkhr3hv inspect x\n```\n"
        "```toml\nkhr3hv = 1\n```\n```\nruns/x/\n```\ntext\n\n"
        "    khr3hv sweep a \\\n        --out b\n\n"
        "- item\n    khr3hv not-a-block\n"
        "```\n$ khr3hv run --x\nkhr3hv run: error: bad\n```\n"
    )
    blocks = shell_blocks(md)
    assert [n for n, _ in blocks] == [1, 14, 19]
    assert [c for _, b in blocks for c in shell_commands(b)] == [
        ("khr3hv run   # c", None),
        ("khr3hv inspect x", None),
        ("khr3hv sweep a --out b", None),
        ("khr3hv run --x", "khr3hv run: error: bad"),
    ]
    assert shell_commands(["python3 -m venv v && v/bin/khr3hv run"]) == [
        ("python3 -m venv v", None),
        ("v/bin/khr3hv run", None),
    ]


def test_shell_commands_found_and_skips_few():
    assert {"README.md", "docs/cli.md", "docs/sweep.md"} <= SHELL.keys()
    cmds = [(name, c) for name, v in SHELL.items() for _, c, _ in v]
    unknown = [
        (name, c)
        for name, c in cmds
        if skip_reason(c) is None
        and not re.match(r"(\S*/)?khr3hv |\.venv/bin/python scripts/", c)
        and not EXAMPLE_INSTALL.match(c)
    ]
    assert not unknown, f"commands the test does not know how to run: {unknown}"
    skipped = [(name, c, skip_reason(c)) for name, c in cmds if skip_reason(c)]
    ran = len(cmds) - len(skipped)
    # 22 run, 16 skipped (5 display, 3 install, 3 synopses, 3 long, port, cluster)
    assert ran >= 10, cmds
    assert len(skipped) <= 16, "a new skipped command: run it if you can\n" + "\n".join(
        map(str, skipped)
    )


def _argv(cmd: str) -> list[str]:
    argv = shlex.split(cmd, comments=True)
    bindir = Path(sys.executable).parent
    if argv[0] == ".venv/bin/python":
        return [sys.executable, str(ROOT / argv[1]), "--help"]
    if re.fullmatch(r"(\S*/)?khr3hv", argv[0]):
        return [str(bindir / "khr3hv"), *argv[1:]]
    raise AssertionError(f"not a command this test runs: {cmd}")


def test_pages_that_run_no_command_here_are_run_by_ci():
    idle = {n for n, v in SHELL.items() if all(skip_reason(c) for _, c, _ in v)}
    assert idle == RUN_BY_CI.keys()
    ci = (ROOT / ".ci" / "run").read_text()
    for name, cmd in RUN_BY_CI.items():
        assert all(skip_reason(c) == "long" for _, c, _ in SHELL[name]), name
        assert any(c.startswith(cmd) for _, c, _ in SHELL[name]), name
        assert f"/khr3hv {cmd.removeprefix('khr3hv ')} " in ci, cmd


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SHELL.keys() - RUN_BY_CI.keys()))
def test_doc_shell_commands_run(name, tmp_path):
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    env = {**os.environ, "MPLBACKEND": "Agg"}
    skipped, ran = [], 0
    for line, cmd, expect in SHELL[name]:
        reason = skip_reason(cmd)
        if reason:
            skipped.append(f"line {line}: {cmd} ({reason})")
            continue
        m = EXAMPLE_INSTALL.match(cmd)
        if m:
            site = install_project(tmp_path / "site", ROOT / "examples" / m.group(2))
            path = [str(site), env.get("PYTHONPATH", "")]
            env["PYTHONPATH"] = os.pathsep.join(filter(None, path))
            ran += 1
            continue
        r = subprocess.run(
            _argv(cmd),
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
        )
        ran += 1
        where = f"{name} block at line {line}: {cmd}\n{r.stderr[-3000:]}"
        if expect is None:
            assert r.returncode == 0, where
        else:
            assert r.returncode == 2, where
            assert r.stderr.strip().splitlines()[-1] == expect, where
    print("\n".join(["skipped:", *skipped]))
    assert ran, f"{name}: no command ran, each was skipped:\n" + "\n".join(skipped)


# Commands that are not run (inline in the text, or skipped above) still name
# a real command or script and only options its --help lists.
INLINE = re.compile(
    r"(?:\.venv/bin/)?python3? scripts/\S+\.py\b|khr3hv [a-z][\w-]*(?= |$)"
)
OPTION = re.compile(r"(?<![\w-])--[a-z][\w-]*")


def inline_commands(path: Path) -> list[tuple[int, str]]:
    """(line, command) of each `khr3hv CMD ...` or `python scripts/X.py ...`
    code span outside fenced blocks (a span may wrap onto the next line)."""
    lines, fenced = [], False
    for line in path.read_text().splitlines():
        if line.startswith("```"):
            fenced = not fenced
            line = ""
        lines.append("" if fenced else line)
    text = "\n".join(lines)
    out = []
    for m in re.finditer(r"`([^`\n]+(?:\n[^`\n]+)?)`", text):
        span = " ".join(m.group(1).split())
        if INLINE.match(span):
            out.append((text.count("\n", 0, m.start()) + 1, span))
    return out


def _help_key(cmd: str) -> tuple[str, ...]:
    argv = cmd.split()
    if argv[0].endswith("khr3hv"):
        return ("khr3hv", argv[1])
    return ("script", next(a for a in argv if a.startswith("scripts/")))


NOT_RUN = sorted(
    {
        (name, line, cmd)
        for p in DOCS
        for name in [str(p.relative_to(ROOT))]
        for line, cmd in inline_commands(p)
    }
    | {
        (name, line, cmd)
        for name, cmds in SHELL.items()
        for line, cmd, _ in cmds
        if skip_reason(cmd) and INLINE.match(cmd)
    }
)


def test_inline_commands_found(tmp_path):
    md = tmp_path / "x.md"
    md.write_text(
        "a `khr3hv run --seed 1` b `khr3hv.run()` `khr3hv run: error: x`\n"
        "```\n`khr3hv sweep`\n```\nsee `.venv/bin/python scripts/a.py\n--n 2`\n"
    )
    assert inline_commands(md) == [
        (1, "khr3hv run --seed 1"),
        (5, ".venv/bin/python scripts/a.py --n 2"),
    ]
    keys = {_help_key(c) for _, _, c in NOT_RUN}
    assert {("khr3hv", "analyze"), ("khr3hv", "fit"), ("khr3hv", "record")} <= keys
    assert ("script", "scripts/gait_compare.py") in keys


@pytest.mark.slow
def test_commands_not_run_have_their_options():
    """A script without argparse is not run (--help would run it) and must
    be given no options."""
    helps: dict[tuple[str, ...], str] = {}
    bad = []
    for name, line, cmd in NOT_RUN:
        key = _help_key(cmd)
        if key not in helps:
            helps[key] = ""
            if key[0] == "khr3hv":
                argv = [str(Path(sys.executable).parent / "khr3hv"), key[1], "--help"]
            else:
                script = ROOT / key[1]
                assert script.is_file(), f"{name}:{line}: no {key[1]}"
                argv = [sys.executable, str(script), "--help"]
                if "argparse" not in script.read_text():
                    argv = []
            if argv:
                r = subprocess.run(argv, capture_output=True, text=True)
                assert r.returncode == 0, f"{name}:{line}: {cmd}\n{r.stderr[-2000:]}"
                helps[key] = r.stdout
        for opt in OPTION.findall(cmd):
            if not re.search(re.escape(opt) + r"(?![\w-])", helps[key]):
                bad.append(f"{name}:{line}: {opt} in `{cmd}`")
    assert not bad, "\n".join(bad)
