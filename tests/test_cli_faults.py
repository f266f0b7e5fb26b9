"""Faults a user meets outside the happy path: a terrain file that includes
itself, TOML nested past what a parser can follow, standard output that is
a closed pipe or a full device. Each gets one line and its exit status,
never a traceback."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from _common import ROOT
from _common import WALK_CSV as WALK

from khr3hv.cli import main


def _one_error(capsys, argv, *words):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    for w in words:
        assert w in err, err
    return err


def test_terrain_file_that_includes_itself(tmp_path, capsys):
    (tmp_path / "self.toml").write_text('preset = "self.toml"\n')
    (tmp_path / "a.toml").write_text('preset = "b.toml"\ndamping = 10.0\n')
    (tmp_path / "b.toml").write_text('[terrain]\npreset = "a.toml"\n')
    out = str(tmp_path / "out")
    _one_error(
        capsys,
        ["run", "--terrain", str(tmp_path / "self.toml"), "--out", out],
        "includes itself: self.toml -> self.toml",
    )
    _one_error(
        capsys,
        ["run", "--terrain", str(tmp_path / "a.toml"), "--out", out],
        "a.toml -> b.toml -> a.toml",
    )
    spec = tmp_path / "sweep.toml"
    spec.write_text(
        "episodes_per_point = 1\n[base.run]\nduration = 0.1\n"
        '[grid]\nterrain.preset = ["a.toml"]\n'
    )
    _one_error(capsys, ["sweep", str(spec), "--out", out], "a.toml -> b.toml -> a.toml")
    assert not (tmp_path / "out").exists()


def test_toml_nested_too_deeply(tmp_path, capsys):
    deep = "[" * 3000 + "]" * 3000
    (tmp_path / "scenario.toml").write_text(f"x = {deep}\n")
    (tmp_path / "ground.toml").write_text(f"x = {deep}\n")
    (tmp_path / "sensor.toml").write_text(f"[sensor]\nx = {deep}\n")
    out = str(tmp_path / "out")
    _one_error(
        capsys,
        ["run", str(tmp_path / "scenario.toml"), "--out", out],
        "scenario.toml: malformed TOML",
    )
    _one_error(
        capsys,
        ["run", "--terrain", str(tmp_path / "ground.toml"), "--out", out],
        "ground.toml: malformed TOML",
    )
    _one_error(
        capsys,
        ["analyze", str(WALK), "--sensor", str(tmp_path / "sensor.toml")],
        "sensor.toml: malformed TOML",
    )


def _khr3hv() -> list[str]:
    return [str(Path(sys.executable).parent / "khr3hv")]


def test_stdout_closed_by_its_reader_is_a_quiet_exit():
    # `khr3hv analyze ... | head -0`: the reader is gone before the table
    p = subprocess.Popen(
        [*_khr3hv(), "analyze", str(WALK)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    p.stdout.close()
    err = p.stderr.read()
    assert p.wait() == 141, err
    assert err == "", err


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="no /dev/full")
def test_stdout_on_a_full_device_is_one_line():
    with open("/dev/full", "w") as full:
        r = subprocess.run(
            [*_khr3hv(), "analyze", str(WALK)],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
        )
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip() == (
        "khr3hv analyze: error: cannot write standard output: No space left on device"
    ), r.stderr


def test_compare_with_an_npz_that_is_not_a_trace(tmp_path, capsys):
    import numpy as np

    objects = tmp_path / "objects.npz"
    np.savez(objects, time=np.array([object()], dtype=object), v_out=np.zeros((1, 2)))
    single = tmp_path / "single.npz"
    with open(single, "wb") as f:
        np.save(f, np.zeros(3))
    for p in (objects, single):
        _one_error(
            capsys,
            ["analyze", str(WALK), "--compare", str(p)],
            f"{p.name}: not a trace saved by khr3hv",
        )


def test_inspect_of_what_is_not_a_regular_file(tmp_path, capsys):
    import os

    fifo = tmp_path / "pipe.rrd"
    os.mkfifo(fifo)
    for p in (str(fifo), "/dev/null"):
        _one_error(capsys, ["inspect", p], "is not a regular file")


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--metrics", ""], "--metrics '': name at least one column"),
        (["--metrics", " , "], "name at least one column"),
        (["--x", "run.seed", "--y", "run.seed"], "both 'run.seed'"),
    ],
)
def test_sweep_plot_options_that_ask_for_nothing(tmp_path, capsys, extra, words):
    _one_error(capsys, ["sweep-plot", str(tmp_path), *extra], words)


def test_out_that_is_a_symbolic_link(tmp_path, capsys):
    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "real")
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    for name in ("link", "dangling"):
        out = str(tmp_path / name)
        _one_error(capsys, ["run", "--out", out], "(a symbolic link) exists")
        _one_error(
            capsys, ["run", "--out", out, "--force"], f"{out!r} is a symbolic link"
        )
    assert (tmp_path / "real").is_dir() and not list((tmp_path / "real").iterdir())


def test_a_utf8_byte_order_mark_is_accepted(tmp_path, capsys):
    bom = b"\xef\xbb\xbf"
    (tmp_path / "ground.toml").write_bytes(bom + b'preset = "smooth-soft"\n')
    (tmp_path / "s.toml").write_bytes(
        bom + b'[terrain]\npreset = "ground.toml"\n[run]\nduration = 0.05\n'
    )
    (tmp_path / "sensor.toml").write_bytes(bom + b"r0 = 1.0e6\n")
    walk = tmp_path / "walk.csv"
    walk.write_bytes(bom + WALK.read_bytes())
    fit = tmp_path / "fit.csv"
    fit_src = ROOT / "examples" / "data" / "fit_static_synthetic.csv"
    fit.write_bytes(bom + fit_src.read_bytes())
    out = tmp_path / "out"
    argv = ["run", str(tmp_path / "s.toml"), "--out", str(out), "--no-rerun"]
    assert main([*argv, "--no-plots", "--quiet"]) == 0, capsys.readouterr().err
    summary = (out / "summary.json").read_text()
    assert '"label": "ground"' in summary and '"stiffness"' in summary
    sensor = ["--sensor", str(tmp_path / "sensor.toml")]
    assert main(["analyze", str(walk), *sensor]) == 0, capsys.readouterr().err
    assert main(["fit", str(fit), "--json", str(tmp_path / "f.json")]) == 0
    assert "Traceback" not in capsys.readouterr().err


def test_a_mistyped_top_level_key_is_matched_to_a_sections_field(tmp_path, capsys):
    (tmp_path / "s.toml").write_text("durration = 5.0\n")
    _one_error(
        capsys,
        ["run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o")],
        "unknown field 'durration' (did you mean 'run.duration'?)",
    )
    (tmp_path / "t.toml").write_text('terain = "smooth-soft"\n')
    _one_error(
        capsys,
        ["run", str(tmp_path / "t.toml"), "--out", str(tmp_path / "o")],
        "(did you mean 'terrain'?)",
    )


def test_type_errors_name_the_type_given(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(
        '[terrain]\npreset = "smooth-soft"\nstiffness = "soft"\n'
    )
    _one_error(
        capsys,
        ["run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o")],
        "stiffness = 'soft' is out of range: must be a number, got a string",
    )


def test_internal_fields_are_not_sweepable():
    from khr3hv import config

    assert "terrain.base_dir" not in config.paths()
    assert "terrain.stiffness" in config.paths()
    assert "controller.balance" in config.paths()
    assert "imu.gyro_noise" in config.paths()


def test_an_invalid_mujoco_gl_is_one_line(tmp_path):
    # `run` never renders, but MuJoCo checks MUJOCO_GL when it is imported
    env = {**os.environ, "MUJOCO_GL": "bogus"}
    out = tmp_path / "r"
    r = subprocess.run(
        [*_khr3hv(), "run", "--duration", "0.01", "--no-rerun", "--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
    )
    assert r.returncode == 2, r.stderr
    err = r.stderr.strip()
    assert "\n" not in err and err.startswith("khr3hv run: error: "), err
    assert "MUJOCO_GL: bogus" in err and "egl" in err, err
    assert not out.exists()


def test_a_mistyped_range_key_is_suggested(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(
        "[base]\nrun.duration = 0.1\n[random]\nn = 2\n"
        '"controller.v_ref" = { mn = 0.6, max = 0.8 }\n'
    )
    _one_error(
        capsys,
        ["sweep", str(spec), "--out", str(tmp_path / "o")],
        "random field 'controller.v_ref': unknown key 'mn' (did you mean 'min'?)",
    )
    assert not (tmp_path / "o").exists()


def test_an_adc_count_out_of_range_is_named(tmp_path, capsys):
    log = tmp_path / "a.csv"
    log.write_text("t_us,adc_l,adc_r\n0,10,10\n1000,1500,10\n2000,10,10\n")
    _one_error(
        capsys,
        ["analyze", str(log)],
        "line 3: adc_l = 1500 is out of range: must be a 10-bit ADC count in [0, 1023]",
    )
    log.write_text("t_us,adc_l,adc_r\n0,10,10\n1000,1,10\n4294967296,10,10\n")
    _one_error(capsys, ["analyze", str(log)], "line 4: t_us = 4294967296")


def test_an_unreachable_viewer_is_our_warning_alone(tmp_path):
    # Rerun's SDK logs the same fault in ANSI colours unless RUST_LOG asks
    env = {k: v for k, v in os.environ.items() if k != "RUST_LOG"}
    out = tmp_path / "r"
    url = "rerun+http://127.0.0.1:1/proxy"  # port 1: nothing listens
    r = subprocess.run(
        [*_khr3hv(), "run", "--duration", "0.01", "--no-plots", "--quiet"]
        + ["--connect", url, "--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
    )
    assert r.returncode == 0, r.stderr
    assert "\x1b[" not in r.stderr and "ERROR" not in r.stderr, r.stderr
    assert "khr3hv run: warning: viewer:" in r.stderr, r.stderr
    assert (out / "recording.rrd").is_file()
