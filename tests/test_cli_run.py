"""`khr3hv run`: files written, summary.json schema, never overwriting."""

import json
import math

import pytest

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
        "fell",
        "fall_time_s",
        "steps",
        "distance_m",
        "mean_step_s",
        "mean_transit_delay_s",
        "peak_force_n",
        "versions",
    ):
        assert key in s, key
    assert s["fell"] is False and s["fall_time_s"] is None
    assert isinstance(s["steps"], int) and s["steps"] >= 1
    assert isinstance(s["distance_m"], float)
    assert s["mean_transit_delay_s"] is None or s["mean_transit_delay_s"] >= 0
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
    # --force replaces it as a whole
    assert main([*argv, "--force"]) == 0
    assert not marker.exists()
    assert (out / "summary.json").exists()
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == [out.name]


def test_existing_out_refused(tmp_path, capsys):
    d = tmp_path / "taken"
    d.mkdir()
    assert main(["run", "--duration", "1", "--no-rerun", "--out", str(d)]) == 2
    assert "exists" in capsys.readouterr().err
    assert list(d.iterdir()) == []


def test_bad_option_exit_code(tmp_path, capsys):
    rc = main(["run", "--terrain", "moon", "--out", str(tmp_path / "x")])
    assert rc == 2
    assert "--terrain = 'moon'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    rc = main(["run", str(tmp_path / "none.toml")])
    assert rc == 2 and "does not exist" in capsys.readouterr().err


def test_crash_leaves_nothing(tmp_path, monkeypatch):
    from khr3hv import episode

    def boom(*a, **k):
        raise RuntimeError("boom")

    monkeypatch.setattr(episode, "run", boom)
    with pytest.raises(RuntimeError):
        main(["run", "--duration", "1", "--quiet", "--out", str(tmp_path / "o")])
    assert list(tmp_path.iterdir()) == []


def test_progress_line_and_tty():
    import io

    from khr3hv.scenario import Progress

    s = io.StringIO()
    p = Progress(1.0, stream=s, tty=False)
    for k in range(100):
        p(k * 0.01)
    lines = s.getvalue().splitlines()
    assert 1 <= len(lines) <= 4 and "\r" not in s.getvalue()
    s = io.StringIO()
    p = Progress(1.0, stream=s, tty=True)
    for k in range(101):
        p(k * 0.01)
    p.done()
    assert s.getvalue().count("\r") == 101 and s.getvalue().endswith(
        "100%  t =   1.00 s\n"
    )
    assert not math.isnan(p.total)
