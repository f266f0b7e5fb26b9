"""Every ```python block of README.md and docs/*.md runs as written: each in
its own interpreter, in an empty temporary directory. A block whose first
line is `# not run: <reason>` is a deliberate fragment and is skipped."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SKIP_MARKER = "# not run:"
TIMEOUT_S = 300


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
        timeout=TIMEOUT_S,
    )
    assert r.returncode == 0, f"{name} line {line}:\n{code}\n{r.stderr[-3000:]}"
