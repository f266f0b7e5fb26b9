"""`khr3hv run`: files written, summary.json schema, never overwriting."""

import json
import os

import pytest
from _common import EPISODE_METRICS, QUICK_RUN

from khr3hv.cli import main


@pytest.fixture(scope="module")
def rerun_run(tmp_path_factory):
    """One short run with Rerun logging (3 s: a completed step)."""
    out = tmp_path_factory.mktemp("cli") / "run"
    rc = main(["run", "--duration", "3", "--quiet", "--out", str(out)])
    assert rc == 0
    return out


def test_writes_files(rerun_run):
    names = sorted(p.name for p in rerun_run.iterdir())
    assert names == ["feet.png", "legs_x.png", "recording.rrd", "summary.json"]
    assert (rerun_run / "recording.rrd").stat().st_size > 10_000
    # nothing half-written left beside it
    assert [p.name for p in rerun_run.parent.iterdir()] == ["run"]


def test_summary_schema(rerun_run):
    s = json.loads((rerun_run / "summary.json").read_text())
    for key in (
        "scenario",
        *EPISODE_METRICS,
        "mean_land_speed_m_s",
        "peak_force_n",
        "versions",
    ):
        assert key in s, key
    assert s["fell"] is False and s["fall_time_s"] is None
    assert isinstance(s["steps"], int) and s["steps"] >= 1
    assert isinstance(s["distance_m"], float)
    assert s["mean_transit_delay_s"] is None or s["mean_transit_delay_s"] >= 0
    assert s["mean_land_speed_m_s"] > 0  # feet come down
    assert set(s["peak_force_n"]) == {"left", "right"}
    # each foot carries at least half the 1.371 kg robot's weight at some point
    assert all(v > 6.7 for v in s["peak_force_n"].values())
    assert s["versions"]["mujoco"] == "4.0.1"
    assert {"khr3hv", "rerun", "numpy"} <= set(s["versions"])
    sc = s["scenario"]
    assert sc["run"]["duration"] == 3.0 and sc["run"]["seed"] == 0
    assert sc["controller"]["name"] == "table2"
    assert sc["terrain"]["label"] == "smooth-hard"
    assert set(s["files"]) == {
        "feet.png",
        "legs_x.png",
        "recording.rrd",
        "summary.json",
    }


def test_default_name_no_rerun_and_refusal(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    argv = ["run", "--duration", "1", "--no-rerun", "--quiet", "--seed", "2"]
    assert main(argv) == 0
    out = tmp_path / "runs" / "smooth-hard-table2-s2"
    assert sorted(p.name for p in out.iterdir()) == [
        "feet.png",
        "legs_x.png",
        "summary.json",
    ]
    first = json.loads((out / "summary.json").read_text())
    assert first["steps"] == 0 and first["scenario"]["run"]["duration"] == 1.0
    assert "fell" in capsys.readouterr().out  # the table
    # a second run refuses, leaves the first untouched
    marker = out / "mine.txt"
    marker.write_text("keep")
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "exists" in err and "--force" in err and "--out" in err
    assert marker.read_text() == "keep"
    # --force refuses: a file a run does not write makes it not an earlier run
    assert main([*argv, "--force"]) == 2
    err = capsys.readouterr().err
    assert "not an earlier khr3hv run" in err and "'mine.txt'" in err
    assert marker.read_text() == "keep"
    assert json.loads((out / "summary.json").read_text()) == first
    # an earlier run's own files: --force replaces it as a whole, and says so
    marker.unlink()
    assert main([*argv, "--force"]) == 0
    err = capsys.readouterr().err
    assert "replacing the earlier run" in err and "summary.json" in err
    assert (out / "summary.json").exists()
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == [out.name]


def test_existing_out_refused(tmp_path, capsys):
    d = tmp_path / "taken"
    d.mkdir()
    assert main(["run", "--duration", "1", "--no-rerun", "--out", str(d)]) == 2
    assert "exists" in capsys.readouterr().err
    assert list(d.iterdir()) == []


def _tree(d):
    """Every path under d with its bytes (None for a directory) and mtime."""
    return {
        str(p.relative_to(d)): (
            p.read_bytes() if p.is_file() else None,
            p.stat().st_mtime_ns,
        )
        for p in sorted(d.rglob("*"))
    }


def _fake_run(d, summary=None, extra=()):
    """A directory shaped like an earlier --no-rerun run's output."""
    d.mkdir()
    files = ["feet.png", "legs_x.png", "summary.json"]
    s = {"scenario": {}, "versions": {"khr3hv": "0"}, "files": files}
    (d / "summary.json").write_text(json.dumps(s if summary is None else summary))
    for n in ("feet.png", "legs_x.png", *extra):
        (d / n).write_bytes(b"png")
    return d


@pytest.mark.parametrize("case", ["thesis", "empty", "foreign-summary", "bad-json"])
def test_force_never_replaces_a_foreign_directory(tmp_path, capsys, case):
    d = tmp_path / "work"
    if case == "thesis":
        d.mkdir()
        (d / "thesis.tex").write_text("\\documentclass{book}")
        (d / "chapters").mkdir()
        (d / "chapters" / "one.tex").write_text("chapter one")
    elif case == "empty":
        d.mkdir()
    elif case == "foreign-summary":
        _fake_run(d, summary={"steps": 3, "files": ["summary.json"]})
    else:
        _fake_run(d)
        (d / "summary.json").write_text("{not json")
    before, around = _tree(d), sorted(tmp_path.iterdir())
    argv = ["run", "--duration", "1", "--no-rerun", "--quiet", "--out", str(d)]
    assert main([*argv, "--force"]) == 2
    err = capsys.readouterr().err
    assert "khr3hv run: error: --force:" in err and "not an earlier khr3hv run" in err
    assert "untouched" in err and "Traceback" not in err
    assert _tree(d) == before and sorted(tmp_path.iterdir()) == around


def test_force_refuses_the_current_directory(tmp_path, monkeypatch, capsys):
    # even one that looks like an earlier run: the cwd is never deleted
    d = _fake_run(tmp_path / "r")
    before = _tree(tmp_path)
    monkeypatch.chdir(d)
    for out in (".", "..", str(d)):
        argv = ["run", "--duration", "1", "--no-rerun", "--quiet", "--out", out]
        assert main([*argv, "--force"]) == 2, out
        err = capsys.readouterr().err
        assert "current directory" in err and "Traceback" not in err, err
    assert _tree(tmp_path) == before


def test_force_rechecks_after_the_episode(tmp_path, monkeypatch, capsys):
    # a file saved into the old run while the episode runs keeps it
    from khr3hv import episode

    d = _fake_run(tmp_path / "r")
    real = episode.run

    def run_and_save(*a, **k):
        (d / "notes.txt").write_text("mine")
        return real(*a, **k)

    monkeypatch.setattr(episode, "run", run_and_save)
    before = _tree(d)
    assert main([*QUICK_RUN, "--out", str(d), "--force"]) == 2
    assert "'notes.txt'" in capsys.readouterr().err
    after = _tree(d)
    assert after.pop("notes.txt")[0] == b"mine"
    assert after == before
    assert [p.name for p in tmp_path.iterdir()] == ["r"]  # no temporary left


def test_bad_option_exit_code(tmp_path, capsys):
    rc = main(["run", "--terrain", "moon", "--out", str(tmp_path / "x")])
    assert rc == 2
    assert "--terrain = 'moon'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    rc = main(["run", str(tmp_path / "none.toml")])
    assert rc == 2 and "does not exist" in capsys.readouterr().err


def test_duration_not_whole_ticks_refused(tmp_path, capsys):
    # 0.015 s used to simulate 0.02 s and report 0.015
    argv = ["run", "--duration", "0.015", "--no-rerun", "--quiet"]
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert (
        "--duration = 0.015 is out of range: must be a whole number of control periods"
        in err
    )
    assert list(tmp_path.iterdir()) == []


def test_crash_leaves_nothing(tmp_path, monkeypatch):
    from khr3hv import episode

    def boom(*a, **k):
        raise RuntimeError("boom")

    monkeypatch.setattr(episode, "run", boom)
    with pytest.raises(RuntimeError):
        main(["run", "--duration", "1", "--quiet", "--out", str(tmp_path / "o")])
    assert list(tmp_path.iterdir()) == []


def test_a_run_without_outputs_reports_the_same_episode(tmp_path, monkeypatch, capsys):
    # it buffers no ticks (only the figures and the recording use them)
    from khr3hv import ticks

    argv = ["run", "--terrain", "non-smooth-soft", "--balance", "imu", "--seed", "3"]
    argv += ["--duration", "1", "--no-rerun", "--out"]
    assert main([*argv, str(tmp_path / "plots"), "--quiet"]) == 0
    made = []
    monkeypatch.setattr(ticks.Recorder, "__init__", lambda *a, **k: made.append(a))
    # quiet as well: no hook at all
    assert main([*argv, str(tmp_path / "quiet"), "--no-plots", "--quiet"]) == 0
    # the progress lines still come without the buffers
    capsys.readouterr()
    assert main([*argv, str(tmp_path / "bare"), "--no-plots"]) == 0
    assert made == []
    err = capsys.readouterr().err
    # lines at a quarter of the simulated time each (the last one comes anyway)
    for line in (" 25%  t =   0.25 / 1 s", " 50%  t =   0.50 / 1 s"):
        assert line in err, err
    a, b, c = (
        json.loads((tmp_path / d / "summary.json").read_text())
        for d in ("plots", "bare", "quiet")
    )
    assert sorted(a.pop("files")) == ["feet.png", "legs_x.png", "summary.json"]
    assert b.pop("files") == c.pop("files") == ["summary.json"]
    for s in (a, b, c):
        del s["wall_time_s"]
    assert a == b == c


def test_v_ref_option(tmp_path, capsys):
    argv = ["run", "--no-rerun", "--no-plots", "--quiet", "--duration", "0.1"]
    out = tmp_path / "v-ref"
    assert main([*argv, "--v-ref", "0.7", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["scenario"]["controller"]["v_ref"] == 0.7
    capsys.readouterr()
    assert main([*argv, "--v-ref", "7", "--out", str(tmp_path / "x")]) == 2
    _one_line_error(capsys, "--v-ref = 7.0 is out of range: must be in (0, 5) V")
    # --vref, its old spelling, is gone (CHANGELOG.md)
    with pytest.raises(SystemExit):
        main([*argv, "--vref", "0.7", "--out", str(tmp_path / "y")])
    assert "unrecognized arguments: --vref" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "hint"),
    [
        (["--terrain", "smoth-soft"], "(did you mean 'smooth-soft'?)"),
        (["--controller", "tabel2"], "(did you mean 'table2'?)"),
        (["--pads", "quadd"], "(did you mean 'quad'?)"),
        (["--sensor", "a201-khr3h"], "(did you mean 'a201-khr3hv'?)"),
    ],
)
def test_mistyped_value_suggests(tmp_path, capsys, args, hint):
    assert main([*RUN, *args, "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, hint)


@pytest.mark.parametrize(
    ("text", "hint"),
    [
        (
            "[run]\ndurration = 1.0\n",
            "unknown field 'durration' (did you mean 'duration'?)",
        ),
        (
            "[controler]\nv_ref = 0.7\n",
            "unknown field 'controler' (did you mean 'controller'?)",
        ),
        ("[controller]\nv_rf = 0.7\n", "(did you mean 'v_ref'?)"),
        ("[adc]\nbitz = 8\n", "(did you mean 'bits'?)"),
    ],
)
def test_mistyped_toml_field_suggests(tmp_path, capsys, text, hint):
    (tmp_path / "s.toml").write_text(text)
    assert main(["run", str(tmp_path / "s.toml"), *RUN[1:]]) == 2
    _one_line_error(capsys, "s.toml: ", hint)


def test_mistyped_option_suggests(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["run", "--durration", "3"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == (
        "khr3hv run: error: unrecognized arguments: --durration "
        "(did you mean '--duration'?)"
    )
    with pytest.raises(SystemExit) as e:
        main(["run", "--seed", "x"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("khr3hv run: error: argument --seed: ")
    with pytest.raises(SystemExit) as e:
        main(["rn"])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("khr3hv: error: ") and "(did you mean 'run'?)" in err


def test_a_file_run_does_not_read_is_refused(tmp_path, capsys):
    (tmp_path / "r.rrd").write_bytes(b"RRF2\0\0\0\0" + bytes(range(200)))
    (tmp_path / "sweep.toml").write_text("[grid]\nseed = [1, 2]\n")
    (tmp_path / "d").mkdir()
    for name, needle in (
        ("r.rrd", "is a Rerun recording, not a scenario file"),
        ("sweep.toml", "a sweep spec, not a scenario file"),
        ("d", "is a directory"),
    ):
        assert main(["run", str(tmp_path / name), *RUN[1:]]) == 2
        _one_line_error(capsys, needle)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "r.rrd", "sweep.toml"]


def _one_line_error(capsys, *needles, last=False):
    err = capsys.readouterr().err.strip()
    if last:  # after the run's header line
        err = err.splitlines()[-1]
    assert err.startswith("khr3hv run: error: ") and "\n" not in err, err
    for n in needles:
        assert n in err, err
    return err


RUN = list(QUICK_RUN)


def test_out_under_a_file_or_with_nul_refused(tmp_path, capsys):
    (tmp_path / "afile").write_text("mine")
    assert main([*RUN, "--out", str(tmp_path / "afile" / "run")]) == 2
    _one_line_error(capsys, "is a file, not a directory")
    assert main([*RUN, "--out", str(tmp_path / "a\0b")]) == 2
    _one_line_error(capsys, "NUL byte")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]
    assert (tmp_path / "afile").read_text() == "mine"


def test_out_in_a_read_only_directory_refused(read_only_dir, capsys):
    ro = read_only_dir
    assert main([*RUN, "--out", str(ro / "run")]) == 2
    _one_line_error(capsys, "is not writable")
    assert list(ro.iterdir()) == []


def test_write_failure_is_an_error_and_leaves_nothing(tmp_path, monkeypatch, capsys):
    # what a read-only file system does to a root run that passed the checks
    from khr3hv import plots

    def denied(*a, **k):
        raise PermissionError(13, "Permission denied", str(tmp_path / "feet.png"))

    monkeypatch.setattr(plots, "plot_run", denied)
    argv = ["run", "--duration", "0.1", "--no-rerun", "--quiet"]
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "cannot write the output", "Permission denied", last=True)
    assert list(tmp_path.iterdir()) == []


def test_non_utf8_scenario_refused(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_bytes(b'name = "caf\xe9"\n')
    assert main(["run", str(p), "--quiet", "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "s.toml: not UTF-8 text (byte 11)")
    assert not (tmp_path / "o").exists()


def test_tiny_duration_refused(tmp_path, capsys):
    assert main([*RUN[:1], "--duration", "1e-6", "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "--duration = 1e-06")
    assert list(tmp_path.iterdir()) == []


def _start_run(out, *extra):
    """A long `khr3hv run` subprocess, returned once its episode runs (its
    temporary directory holds the owner lock)."""
    import subprocess
    import sys
    import time

    proc = subprocess.Popen(
        [sys.executable, "-m", "khr3hv", "run", "--duration", "600", "--quiet"]
        + [*extra, "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    while not list(out.parent.glob(f".{out.name}.tmp-*/.owner")):
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.02)
    return proc


@pytest.mark.parametrize(
    "sig,extra",
    [("SIGINT", ["--no-rerun"]), ("SIGTERM", ["--no-rerun"]), ("SIGTERM", [])],
)
def test_signal_exit_code_and_cleanup(tmp_path, sig, extra):
    import signal

    out = tmp_path / "run"
    proc = _start_run(out, "--no-plots", *extra)
    num = signal.Signals[sig]
    proc.send_signal(num)
    assert proc.wait() == 128 + num
    err = proc.stderr.read()
    assert f"interrupted ({sig})" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_killed_run_temp_dir_removed_by_the_next_run(tmp_path, capsys):
    import fcntl
    import signal

    from khr3hv import scenario

    out = tmp_path / "run"
    proc = _start_run(out, *RUN[3:5])
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL  # SIGKILL ends it at once
    (dead,) = tmp_path.glob(".run.tmp-*")
    # one of another (old or foreign) writer and one a live run holds: kept
    (tmp_path / ".run.tmp-foreign").mkdir()
    live = tmp_path / ".run.tmp-live"
    live.mkdir()
    fd = os.open(live / scenario.OWNER_FILE, os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        capsys.readouterr()
        assert main([*RUN[:1], "--duration", "0.05", *RUN[3:], "--out", str(out)]) == 0
    finally:
        os.close(fd)
    err = capsys.readouterr().err
    assert f"removed {dead.name!r}, left by a killed run (pid {proc.pid})" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        ".run.tmp-foreign",
        ".run.tmp-live",
        "run",
    ]
    assert sorted(os.listdir(out)) == ["summary.json"]
