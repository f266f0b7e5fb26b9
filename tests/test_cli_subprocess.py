"""The `khr3hv` console script as a user runs it: separate processes."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from _common import EPISODE_METRICS


def khr3hv(*args, cwd):
    exe = Path(sys.executable).parent / "khr3hv"
    cmd = [str(exe)] if exe.exists() else [shutil.which("khr3hv") or "khr3hv"]
    return subprocess.run(
        [*cmd, *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
    )


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """`khr3hv run` with no scenario options: the default 10 s scenario."""
    cwd = tmp_path_factory.mktemp("cwd")
    r = khr3hv("run", "--quiet", cwd=cwd)
    assert r.returncode == 0, r.stderr
    return cwd / "runs" / "smooth-hard-table2-s0", r


def test_default_run_writes_its_files(default_run):
    out, r = default_run
    assert sorted(p.name for p in out.iterdir()) == [
        "feet.png",
        "legs_x.png",
        "recording.rrd",
        "summary.json",
    ]
    s = json.loads((out / "summary.json").read_text())
    assert s["scenario"]["run"]["duration"] == 10.0
    assert s["scenario"]["terrain"]["label"] == "smooth-hard"
    assert s["fell"] is False and s["steps"] >= 6 and s["distance_m"] >= 0.10
    assert "steps" in r.stdout  # the printed table


def test_rerun_refuses_and_keeps_the_old_run(default_run):
    out, _ = default_run
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    r = khr3hv("run", "--quiet", cwd=out.parents[1])
    assert r.returncode != 0 and "exists" in r.stderr
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before


def test_inspect_reproduces_summary(default_run):
    out, _ = default_run
    r = khr3hv("inspect", out / "recording.rrd", "--json", cwd=out)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    want = json.loads((out / "summary.json").read_text())
    for k in EPISODE_METRICS:
        assert got[k] == want[k], k


def test_toml_scenario(tmp_path):
    (tmp_path / "s.toml").write_text(
        'terrain = "smooth-soft"\n[run]\nduration = 1.0\nseed = 2\n'
    )
    r = khr3hv("run", "s.toml", "--no-rerun", "--quiet", "--out", "o", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["scenario"]["run"]["seed"] == 2
    assert s["scenario"]["terrain"]["label"] == "smooth-soft"


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["--duration", "-1"], "--duration"),
        (["--terrain", "lava"], "--terrain"),
        (["--v-ref", "7"], "--v-ref"),
        (["--controller", "dance"], "--controller"),
    ],
)
def test_bad_option_is_named(tmp_path, args, named):
    r = khr3hv("run", "--no-rerun", *args, cwd=tmp_path)
    assert r.returncode == 2 and named in r.stderr, r.stderr
    assert r.stderr.startswith("khr3hv run: error: "), r.stderr
    assert not (tmp_path / "runs").exists()


def test_bad_toml_field_is_named(tmp_path):
    (tmp_path / "s.toml").write_text("[run]\ndurration = 1.0\n")
    r = khr3hv("run", "s.toml", "--no-rerun", cwd=tmp_path)
    assert r.returncode == 2 and "durration" in r.stderr, r.stderr


@pytest.mark.parametrize(
    ("args", "prefix", "needle"),
    [
        (["run", "--seed", "x"], "khr3hv run", "--seed"),
        (["run", "--durration", "1"], "khr3hv run", "did you mean '--duration'?"),
        (["sweep", "s.toml"], "khr3hv sweep", "--out"),
        (["sweep", "none.toml", "--out", "o"], "khr3hv sweep", "does not exist"),
        (["sweep-plot", "nowhere"], "khr3hv sweep-plot", "does not exist"),
        (["sweep-plot", "d", "--forse"], "khr3hv sweep-plot", "'--force'"),
        (["inspect", "none.rrd"], "khr3hv inspect", "does not exist"),
        (["view", "--polcy", "x"], "khr3hv view", "did you mean '--policy'?"),
        (["analyze", "none.csv"], "khr3hv analyze", "none.csv"),
        (["analyze", "x.csv", "--vref", "1"], "khr3hv analyze", "--v-ref"),
        (["fit", "none.csv"], "khr3hv fit", "none.csv"),
        (["record", "--port", "/dev/null"], "khr3hv record", "--out"),
        (["rn"], "khr3hv", "did you mean 'run'?"),
    ],
)
def test_every_error_has_the_command_prefix(tmp_path, args, prefix, needle):
    r = khr3hv(*args, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    last = r.stderr.strip().splitlines()[-1]  # after argparse's usage lines
    assert last.startswith(f"{prefix}: error: ") and needle in last, r.stderr
    assert "Traceback" not in r.stderr


# what a command's help must not wait for: MuJoCo and the sensor plugin, the
# simulation, the plotting, recording and table libraries
HEAVY = ("mujoco", "dm_control", "scipy", "matplotlib", "rerun", "pyarrow", "ray")
HEAVY_OWN = ("khr3hv.sensor", "khr3hv.scene", "khr3hv.episode", "khr3hv.sweep")
# `python -m khr3hv ARGS` in this interpreter, then the modules it loaded
HELP = """
import json, runpy, sys
sys.argv = ["khr3hv", *sys.argv[1:]]
try:
    runpy.run_module("khr3hv", run_name="__main__", alter_sys=True)
except SystemExit as e:
    assert e.code in (0, None), e.code
print(json.dumps(sorted(sys.modules)))
"""


@pytest.mark.parametrize("args", [["--help"], ["--version"], ["run", "--help"]])
def test_help_needs_no_mujoco(args):
    """A fresh interpreter: `khr3hv --help` and a command's help import no
    MuJoCo; the sensor plugin registers when a model is first built."""
    r = subprocess.run(
        [sys.executable, "-c", HELP, *args],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    *shown, loaded = r.stdout.splitlines()
    assert args == ["--version"] or shown[0].startswith("usage: khr3hv"), shown
    loaded = json.loads(loaded)
    heavy = [m for m in loaded if m.split(".")[0] in HEAVY or m.startswith(HEAVY_OWN)]
    assert "khr3hv.cli.run" in loaded and heavy == [], heavy


def test_one_spelling_per_option():
    from khr3hv.cli import build_parser

    p = build_parser()
    # --v-ref in run and analyze, --duration in run, record and view; the old
    # spellings --vref and --time-limit are gone (CHANGELOG.md)
    assert p.parse_args(["run", "--v-ref", "0.7"]).v_ref == 0.7
    assert p.parse_args(["analyze", "x.csv", "--v-ref", "0.7"]).v_ref == 0.7
    assert p.parse_args(["view", "--duration", "2"]).duration == 2.0
    for argv in (["run", "--vref=1"], ["view", "--time-limit=2"]):
        assert p.parse_known_args(argv)[1] == argv[1:]
    assert p.parse_args(["sweep-plot", "d", "--force"]).force


def test_view_suggests_a_terrain(monkeypatch, capsys):
    from khr3hv.cli import main

    monkeypatch.setenv("DISPLAY", ":0")  # past the display check, no window
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    assert main(["view", "--terrain", "smoth-soft"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("khr3hv view: error: --terrain = 'smoth-soft'"), err
    assert "(did you mean 'smooth-soft'?)" in err and "\n" not in err
