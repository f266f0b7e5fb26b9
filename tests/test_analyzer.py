"""Analyzer: log loading and event detection on traces with known events, and
the analyze and fit commands' checks of their files."""

import numpy as np
import pytest
from _common import EXAMPLE_DATA as EXAMPLES
from _common import WALK_CSV

from khr3hv import hardware
from khr3hv.events import CONTACT_FORCE, MIN_AIR_TIME


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("t_us,adc_l,adc_r\n100,1,1\n50000,1,1\n40000,1,1\n", "line 4: time does not"),
        ("t_us,adc_l,adc_r\n100,1,1\nxx\n", "line 3: malformed"),
        ("time,a,b\n1,1,1\n", "header"),
    ],
)
def test_load_csv_errors(tmp_path, text, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(ValueError, match=match):
        hardware.load_csv(p)


def _micros(path, times, banner=""):
    rows = "".join(f"{t},100,101\n" for t in times)
    path.write_text(f"{banner}{hardware.HEADER}\n{rows}")
    return path


def test_only_a_real_wrap_is_unwrapped(tmp_path, capsys):
    from khr3hv import cli

    # a wrap with a 0.5 s gap across it (dropped samples) is still one
    top = (1 << 32) - 400_000
    log = hardware.load_csv(_micros(tmp_path / "w.csv", [top - 10_000, top, 100_000]))
    np.testing.assert_allclose(log.t, [0, 0.01, 0.51])
    # a reset from 3.0e9 us to 5 us is not: 500 rows each side
    before = [3_000_000_000 + 10_000 * k for k in range(500)]
    after = [5 + 10_000 * k for k in range(500)]
    p = _micros(tmp_path / "reset.csv", before + after)
    with pytest.raises(ValueError, match=r"line 502: time does not increase: back"):
        hardware.load_csv(p)
    assert cli.main(["analyze", str(p)]) == 2
    out, err = capsys.readouterr()
    assert "not a micros() wrap" in err and "3004990000 to 5 us" in err
    assert "samples" not in out
    # nor a jump back that lands far from 0
    near = [(1 << 32) - 20_000, (1 << 32) - 10_000, 3_000_000]
    with pytest.raises(ValueError, match="line 4: time does not increase"):
        hardware.load_csv(_micros(tmp_path / "far.csv", near))


@pytest.mark.parametrize(
    "col, value",
    [(c, v) for c in (0, 1, 2) for v in ("nan", "inf", "-inf", "1e308")]
    + [(0, "2e6"), (1, "51"), (2, "-60")],
)
def test_volts_csv_rejects_non_finite_and_huge(tmp_path, col, value):
    rows = [["0", "0.5", "0.5"], ["0.01", "0.5", "0.5"], ["0.02", "0.5", "0.5"]]
    rows[1][col] = value
    p = tmp_path / "v.csv"
    p.write_text("t_s,v_l,v_r\n" + "".join(",".join(r) + "\n" for r in rows))
    name = ("t_s", "v_l", "v_r")[col]
    rng = "[-1e6, 1e6] s" if col == 0 else "[-50, 50] V"
    with pytest.raises(ValueError) as e:
        hardware.load_csv(p)
    msg = str(e.value)
    assert msg.startswith(f"v.csv: line 3: {name} = ") and rng in msg, msg
    assert "is out of range: must be a finite number in" in msg


@pytest.mark.parametrize(
    "field, value, allowed",
    [
        ("adc_ref_v", "nan", "in (0, 50] V"),
        ("adc_ref_v", "-5", "in (0, 50] V"),
        ("adc_ref_v", "0", "in (0, 50] V"),
        ("adc_ref_v", "inf", "in (0, 50] V"),
        ("adc_ref_v", "five", "in (0, 50] V"),
        ("adc_bits", "0", "an integer in [1, 24]"),
        ("adc_bits", "10.5", "an integer in [1, 24]"),
        ("adc_bits", "nan", "an integer in [1, 24]"),
    ],
)
def test_bad_banner_field_is_named(tmp_path, capsys, field, value, allowed):
    from khr3hv import cli

    banner = f"{hardware.BANNER} 1 rate_hz=100 {field}={value}\n"
    p = _micros(tmp_path / "b.csv", [0, 10_000, 20_000], banner)
    with pytest.raises(ValueError) as e:
        hardware.load_csv(p)
    assert str(e.value) == (
        f"b.csv: line 1: banner {field} = {value} is out of range: must be {allowed}"
    )
    assert cli.main(["analyze", str(p)]) == 2
    out, err = capsys.readouterr()
    assert f"banner {field} = {value}" in err and out == ""


def _trace(period=0.01, dur=4.0, *, steps, v0=0.455, v_stance=0.85, ramp=0.08):
    """One foot: in contact at the start, then for each (lift, land) a swing;
    after landing V ramps linearly from v0 to v_stance over `ramp` s."""
    t = np.arange(0, dur, period)
    v = np.full_like(t, v_stance)
    for lift, land in steps:
        v[(t >= lift) & (t < land)] = v0
        after = (t >= land) & (t < land + ramp)
        v[after] = v0 + 0.01 + (v_stance - v0 - 0.01) * (t[after] - land) / ramp
    return t, v


def test_events_known_delays():
    vc, vr = hardware.contact_threshold(), 0.75
    steps = [(0.5, 1.0), (2.0, 2.6), (3.3, 3.32)]  # last: too short in the air
    t, v = _trace(steps=steps)
    f = hardware.detect_foot(t, v, v_contact=vc, v_ref=vr)
    np.testing.assert_allclose(f.steps, [1.0, 2.6])
    # 0.465 + 0.385 (t - land) / 0.08 > 0.75 from t - land > 0.0592: 0.06
    np.testing.assert_allclose(f.delays, [0.06, 0.06], atol=1e-9)
    assert len(f.contacts) == 4 and np.isnan(f.contacts[-1][1])
    # 90 % level 0.8106 V from t - land > 0.0718; stance ends one sample
    # before lift-off
    np.testing.assert_allclose(f.loading, [0.08, 0.08], atol=1e-9)
    np.testing.assert_allclose(f.unloading, [0.01, 0.01], atol=1e-9)


def test_events_lift_before_vref_and_min_air():
    vc = hardware.contact_threshold()
    t = np.arange(0, 2, 0.01)
    v = np.full_like(t, 0.85)
    v[(t >= 0.2) & (t < 0.5)] = 0.45
    v[(t >= 0.5) & (t < 0.6)] = 0.6  # lands, never reaches V_REF, lifts
    v[(t >= 0.6) & (t < 0.6 + MIN_AIR_TIME - 0.01)] = 0.45  # 20 ms: no step
    f = hardware.detect_foot(t, v, v_contact=vc, v_ref=0.75)
    np.testing.assert_allclose(f.steps, [0.5])
    # a bounce does not end the wait for V_REF (khr3hv.events): 0.62 - 0.5
    np.testing.assert_allclose(f.delays, [0.12], atol=1e-9)
    # a real lift-off (MIN_AIR_TIME) before V_REF does: no delay
    v[(t >= 0.6) & (t < 0.6 + MIN_AIR_TIME)] = 0.45
    f = hardware.detect_foot(t, v, v_contact=vc, v_ref=0.75)
    np.testing.assert_allclose(f.steps, [0.5, 0.63])
    assert np.isnan(f.delays[0]) and f.delays[1] == 0.0
    # exactly MIN_AIR_TIME out of contact is a step (as episode's tick count)
    v2 = np.full_like(t, 0.85)
    v2[(t >= 0.2) & (t < 0.2 + MIN_AIR_TIME - 1e-9)] = 0.45
    f2 = hardware.detect_foot(t, v2, v_contact=vc, v_ref=0.75)
    np.testing.assert_allclose(f2.steps, [0.23]) and np.testing.assert_allclose(
        f2.delays, [0.0]
    )


def test_contact_threshold_matches_episode_force():
    from khr3hv.sensor import SensorParams, steady_state

    p = SensorParams()
    vc = hardware.contact_threshold(p)
    assert vc == pytest.approx(float(steady_state(p, CONTACT_FORCE)["V_out"]))
    assert float(steady_state(p, 0.0)["V_out"]) < vc


def test_analyze_summary_and_bad_thresholds():
    t, vl = _trace(steps=[(0.5, 1.0), (2.0, 2.6)])
    _, vr = _trace(steps=[(1.4, 1.8), (3.0, 3.5)])
    log = hardware.Log(t=t, v=np.stack([vl, vr], 1))
    s = hardware.analyze(log, v_ref=0.75).summary()
    assert s["steps"] == 4 and s["steps_l"] == 2 and s["steps_r"] == 2
    assert s["mean_step_s"] == pytest.approx((3.5 - 1.0) / 3)
    assert s["mean_transit_delay_s"] == pytest.approx(0.06)
    with pytest.raises(ValueError, match="below v_ref"):
        hardware.analyze(log, v_contact=0.8, v_ref=0.75)


def test_example_walk_and_fig(tmp_path):
    log = hardware.load(EXAMPLES / "analyzer_walk_synthetic.csv")
    assert log.v.shape == (1000, 2) and log.lsb == pytest.approx(5 / 1024)
    an = hardware.analyze(log)
    assert an.v_contact[0] == pytest.approx(0.455 + 2 * 5 / 1024, abs=1e-3)
    assert an.summary()["steps"] > 0
    png = hardware.plot([(log, an), (log, an)], tmp_path / "f.png")
    assert png.stat().st_size > 10_000
    with pytest.raises(FileExistsError):
        hardware.plot([(log, an)], png)


def test_cli_analyze_compare_npz(tmp_path):
    from khr3hv import cli, episode

    r = episode.run(episode.EpisodeConfig(duration=3.0), seeds=[0], trace=True)
    npz = hardware.save_trace(r, tmp_path / "sim.npz")
    with pytest.raises(FileExistsError):
        hardware.save_trace(r, npz)
    sim = hardware.load(npz)
    np.testing.assert_allclose(sim.v, r.trace["adc_counts"][:, 0] * 5 / 1024)
    assert sim.meta["metrics"]["steps"] == r.metrics["steps"][0]
    out = tmp_path / "a.json"
    rc = cli.main(
        [
            "analyze",
            str(EXAMPLES / "analyzer_walk_synthetic.csv"),
            "--compare",
            str(npz),
            "--json",
            str(out),
            "--plot",
            str(tmp_path / "a.png"),
        ]
    )
    assert rc == 0 and out.exists() and (tmp_path / "a.png").exists()
    assert cli.main(["analyze", str(tmp_path / "missing.csv")]) == 2


def test_compare_with_rrd_recording(tmp_path):
    from khr3hv import cli

    out = tmp_path / "run"
    argv = ["run", "--duration", "2.0", "--terrain", "smooth-soft", "--quiet",
            "--no-plots", "--out", str(out)]  # fmt: skip
    assert cli.main(argv) == 0
    log = hardware.load(out / "recording.rrd")
    assert log.v.shape == (200, 2) and log.lsb == pytest.approx(5 / 1024)
    assert np.all(np.diff(log.t) > 0) and "metrics" in log.meta
    rc = cli.main(["analyze", str(EXAMPLES / "analyzer_walk_synthetic.csv"),
                   "--compare", str(out / "recording.rrd")])  # fmt: skip
    assert rc == 0


def test_rrd_gives_the_analysis_of_the_runs_own_adc_trace(tmp_path):
    """One episode, both recorded (.rrd) and traced (.npz): loading the
    recording gives the same ADC counts, volts, steps and transit delays as
    the trace, directly and through `analyze --compare`."""
    import json

    from khr3hv import cli, episode, recording, ticks

    cfg = episode.EpisodeConfig(duration=3.5, terrain="smooth-soft")
    rrd = tmp_path / "recording.rrd"
    stream = recording.open_stream(path=rrd)
    adc = {"bits": cfg.adc.bits, "full_scale": cfg.adc.full_scale, "period": 0.01}
    log = recording.RerunLog(
        stream, v_ref=hardware.default_v_ref(), scenario={"adc": adc}
    )
    rec = ticks.Recorder(adc_lsb=cfg.adc.lsb, log=log)
    r = episode.run(cfg, seeds=[0], trace=True, on_tick=rec)
    rec.finish()
    stream.flush()
    stream.disconnect()
    npz = hardware.save_trace(r, tmp_path / "trace.npz")

    from_rrd, from_npz = hardware.load(rrd), hardware.load(npz)
    np.testing.assert_array_equal(from_rrd.counts, r.trace["adc_counts"][:, 0])
    np.testing.assert_array_equal(from_rrd.v, from_npz.v)
    np.testing.assert_allclose(from_rrd.t, from_npz.t, atol=1e-12)
    assert from_rrd.counts.max() > 100  # counts, not volts rounded
    a_rrd, a_npz = hardware.analyze(from_rrd), hardware.analyze(from_npz)
    s = a_rrd.summary()
    assert s["steps"] >= 1 and s["transit_delays_measured"] >= 1
    assert 0 < s["mean_transit_delay_s"] < 0.5
    for f_rrd, f_npz in zip(a_rrd.feet, a_npz.feet, strict=True):
        np.testing.assert_allclose(f_rrd.steps, f_npz.steps, atol=1e-12)
        np.testing.assert_allclose(f_rrd.delays, f_npz.delays, atol=1e-12)
    assert s == pytest.approx(a_npz.summary(), nan_ok=True)

    out = tmp_path / "a.json"
    rc = cli.main(["analyze", str(npz), "--compare", str(rrd), "--json", str(out)])
    assert rc == 0
    both = json.loads(out.read_text())
    assert both["recording.rrd"] == pytest.approx(both["trace.npz"], nan_ok=True)
    assert both["recording.rrd"]["steps"] == s["steps"]


WALK = str(WALK_CSV)


def _analyze_error(capsys, *needles, cmd="analyze"):
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"khr3hv {cmd}: error: ") and "\n" not in err, err
    for n in needles:
        assert n in err, err


def test_analyze_refuses_unwritable_outputs_before_writing(tmp_path, capsys):
    from khr3hv import cli

    (tmp_path / "afile").write_text("mine")
    cases = [
        (["--plot", str(tmp_path / "x.txt")], "unknown image type '.txt'"),
        (["--plot", str(tmp_path / "afile" / "x.png")], "afile' is a file"),
        (["--json", str(tmp_path / "nodir" / "s.json")], "does not exist"),
        (["--json", str(tmp_path / "a\0b")], "NUL byte"),
        # a good --json does not get written when --plot is bad
        (
            ["--json", str(tmp_path / "s.json"), "--plot", str(tmp_path / "x.txt")],
            ".txt",
        ),
    ]
    for opts, needle in cases:
        assert cli.main(["analyze", WALK, *opts]) == 2, opts
        _analyze_error(capsys, needle)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]
    assert (tmp_path / "afile").read_text() == "mine"


def test_analyze_refuses_a_read_only_directory(read_only_dir, capsys):
    from khr3hv import cli

    ro = read_only_dir
    for opt in ("--plot", "--json"):
        assert cli.main(["analyze", WALK, opt, str(ro / "x.png")]) == 2
        _analyze_error(capsys, "is not writable")
    assert list(ro.iterdir()) == []


def test_analyze_write_failure_removes_what_it_wrote(tmp_path, monkeypatch, capsys):
    # a read-only file system, which root meets too: the plot fails after
    # the summary was written
    from khr3hv import cli

    def denied(items, path):
        open(path, "xb").close()  # as savefig leaves it
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(hardware, "plot", denied)
    argv = ["--json", str(tmp_path / "s.json"), "--plot", str(tmp_path / "p.png")]
    assert cli.main(["analyze", WALK, *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "cannot write" in err and "Permission denied" in err and "p.png" in err
    assert list(tmp_path.iterdir()) == []


def test_fit_refuses_an_unknown_plot_suffix(tmp_path, capsys):
    from khr3hv import cli

    data = str(EXAMPLES / "fit_static_synthetic.csv")
    out = tmp_path / "p.toml"
    argv = ["fit", data, "--out", str(out), "--plot", str(tmp_path / "f.txt")]
    assert cli.main(argv) == 2
    _analyze_error(capsys, "unknown image type '.txt'", cmd="fit")
    assert list(tmp_path.iterdir()) == []


def test_analyze_interrupted_while_writing_leaves_nothing(tmp_path, monkeypatch):
    from khr3hv import cli

    def interrupted(items, path):
        open(path, "xb").close()
        raise KeyboardInterrupt

    monkeypatch.setattr(hardware, "plot", interrupted)
    argv = ["--json", str(tmp_path / "s.json"), "--plot", str(tmp_path / "p.png")]
    assert cli.main(["analyze", WALK, *argv]) == 130
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("cmd", ["analyze", "fit"])
def test_a_file_the_command_does_not_read_is_one_line(tmp_path, capsys, cmd):
    from khr3hv import cli

    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00" + bytes(range(256)) * 8)
    (tmp_path / "r.rrd").write_bytes(b"RRF2\0\0\0\0" + bytes(range(256)))
    (tmp_path / "d.csv").mkdir()
    cases = [
        ("bin.csv", "is not a text file (byte 0)"),
        ("d.csv", "is a directory"),
    ]
    if cmd == "fit":
        cases.append(("r.rrd", "a recording is read with `khr3hv inspect`"))
    for name, needle in cases:
        assert cli.main([cmd, str(tmp_path / name)]) == 2, name
        _analyze_error(capsys, needle, cmd=cmd)


def test_mistyped_values_suggest(tmp_path, capsys):
    from khr3hv import cli

    data = str(EXAMPLES / "fit_static_synthetic.csv")
    cases = [
        (["analyze", WALK, "--sensor", "a201-khr3h"], "analyze", "'a201-khr3hv'"),
        (["fit", data, "--free", "r0,p"], "fit", "--free field 'p' is unknown"),
        (
            ["record", "--port", "/dev/null", "--out", str(tmp_path / "r.csv")]
            + ["--rerun", "spwan"],
            "record",
            "(did you mean 'spawn'?)",
        ),
    ]
    for argv, cmd, needle in cases:
        assert cli.main(argv) == 2, argv
        _analyze_error(capsys, needle, cmd=cmd)
    assert list(tmp_path.iterdir()) == []


def test_analyze_json_has_no_nan(tmp_path):
    """A metric with no value (a log with no steps) is null in the JSON
    summary: NaN is not JSON."""
    import json

    from khr3hv.cli import main

    log = tmp_path / "still.csv"
    log.write_text(
        "t_s,v_l,v_r\n" + "".join(f"{k * 0.01:.2f},0.6,0.6\n" for k in range(300))
    )
    out = tmp_path / "s.json"
    assert main(["analyze", str(log), "--json", str(out)]) == 0
    text = out.read_text()
    assert "NaN" not in text
    data = json.loads(text)
    values = [v for s in data.values() for v in s.values()]
    assert None in values  # the undefined metrics


def test_contact_threshold_below_the_logs_baseline_is_named(tmp_path, capsys):
    """A preset fitted on another sensor puts v_contact under this log's
    unloaded level: no step could be seen, and the command says so instead
    of printing 0 steps and NaN."""
    from khr3hv.cli import main

    fitted = tmp_path / "fitted.toml"
    # as `khr3hv fit examples/data/fit_static_synthetic.csv` writes it
    fitted.write_text("r0 = 1.5e6\npi = 1.4e-6\nkn = 3.9e17\n")
    walk = EXAMPLES / "analyzer_walk_synthetic.csv"
    assert main(["analyze", str(walk), "--sensor", str(fitted)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("khr3hv analyze: error: left foot: 100 % of the samples")
    assert "unloaded level is about 0.4" in err and "--v-contact" in err
    assert main(["analyze", str(walk), "--v-contact", "0.3"]) == 2
    assert "(--v-contact)" in capsys.readouterr().err
    assert main(["analyze", str(walk)]) == 0
