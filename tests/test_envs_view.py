"""`khr3hv view`: argument parsing and the failure paths without a display."""

import os
import subprocess
import sys

import pytest

from khr3hv import cli
from khr3hv.cli import view


def test_display_problem():
    assert "no display" in view.display_problem({}, "linux")
    assert view.display_problem({"DISPLAY": ":0"}, "linux") is None
    assert view.display_problem({"WAYLAND_DISPLAY": "w"}, "linux") is None
    assert view.display_problem({}, "darwin") is None
    msg = view.display_problem({"DISPLAY": ":0", "MUJOCO_GL": "egl"}, "linux")
    assert "MUJOCO_GL=egl" in msg
    assert view.display_problem({"DISPLAY": ":0", "MUJOCO_GL": "glfw"}, "linux") is None


def test_no_display_fails_clearly(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    assert cli.main(["view"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("khr3hv view: error: no display")


def test_bad_arguments_are_named_before_the_display(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    for argv, word in (
        (["--policy", "nope"], "--policy"),
        (["--duration", "-1"], "duration"),
    ):
        assert cli.main(["view", *argv]) == 2
        err = capsys.readouterr().err
        assert err.startswith("khr3hv view: error:") and word in err, err
        assert "no display" not in err


def test_the_removed_options_are_refused(capsys):
    # --env had one legal value, walk; --time-limit is --duration's old name
    for argv in (["view", "--env", "walk"], ["view", "--time-limit", "1"]):
        with pytest.raises(SystemExit):
            cli.main(argv)
        assert "unrecognized arguments" in capsys.readouterr().err


def test_bad_terrain(monkeypatch, capsys):
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    assert cli.main(["view", "--terrain", "lava"]) == 2
    assert "terrain" in capsys.readouterr().err


def test_unreachable_display_fails_clearly():
    # a display that names no X server: the viewer's window cannot open
    env = {
        k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "WAYLAND_DISPLAY")
    }
    env["DISPLAY"] = ":97"
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "khr3hv",
            "view",
            "--duration",
            "0.1",
        ],
        env=env,
        capture_output=True,
        text=True,
    )
    assert p.returncode == 1, p.stderr
    assert "khr3hv view: error: the viewer could not open a window" in p.stderr
