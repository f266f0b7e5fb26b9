"""Calibration: the fit recovers known parameters within its uncertainties,
identifiability is reported, presets round-trip through TOML."""

import numpy as np
import pytest
from _common import EXAMPLE_DATA as EXAMPLES

from khr3hv.hardware import fit
from khr3hv.sensor import SensorParams, preset


def _truth(path):
    line = next(s for s in path.read_text().splitlines() if s.startswith("# truth"))
    return {k: float(v) for k, v in (kv.split("=") for kv in line.split()[2:])}


def test_static_fit_recovers_known_params():
    truth = SensorParams(r0=2.0e6, pi=1.2e-6, kn=3e17)
    force = np.repeat(np.linspace(0, 20, 21), 2)
    rng = np.random.default_rng(3)
    v = fit.model_static(truth, force) + rng.normal(0, 2e-3, force.shape)
    res = fit.fit(fit.FitData("static", force, v))
    assert res.free == fit.STATIC_FREE
    for k in res.free:
        assert abs(res.values[k] - getattr(truth, k)) < 4 * res.stderr[k], k
    assert res.rms == pytest.approx(2e-3, rel=0.3)
    assert res.params.ks == SensorParams().ks  # held fixed
    assert res.condition < 1e3


def test_static_with_ks_free_is_not_identifiable():
    force = np.linspace(0, 20, 21)
    v = fit.model_static(SensorParams(), force)
    res = fit.fit(
        fit.FitData("static", force, v + 1e-3 * np.sin(force)),
        free=("r0", "pi", "kn", "ks"),
    )
    assert res.condition > 1e5
    assert res.stderr["ks"] > res.values["ks"]  # uncertainty above 100 %


@pytest.mark.parametrize(
    "name", ["fit_static_synthetic.csv", "fit_dynamic_synthetic.csv"]
)
def test_shipped_examples_recover_their_truth(name):
    path = EXAMPLES / name
    text = path.read_text()
    assert "SYNTHETIC" in text.splitlines()[0]
    data = fit.load_data(path)
    res = fit.fit(data)
    truth = _truth(path)
    assert set(res.free) == set(truth)
    for k, v in truth.items():
        assert abs(res.values[k] - v) < 3 * res.stderr[k], (k, res.values[k], v)


def test_dynamic_model_matches_statics_at_rest():
    p = SensorParams(ms=1e-4, bs=5.0)
    t = np.arange(0, 2000) * 1e-6
    force = np.where(t > 1e-4, 8.0, 0.0)
    v = fit.model_dynamic(p, t, force)
    assert v[-1] == pytest.approx(float(fit.model_static(p, 8.0)), abs=1e-6)
    assert v.max() > v[-1] + 1e-3  # underdamped: overshoot


def test_toml_round_trip_and_errors(tmp_path):
    p = SensorParams(r0=1.5e6, pi=1.3e-6, kn=2e17, circuit="inverting")
    path = fit.write_sensor_toml(p, tmp_path / "s.toml", ["fitted"])
    assert fit.load_sensor_toml(path) == p
    with pytest.raises(FileExistsError):
        fit.write_sensor_toml(p, path)
    (tmp_path / "b.toml").write_text('base = "a201-khr3hv-inverting"\npi = 1e-6\n')
    q = fit.load_sensor_toml(tmp_path / "b.toml")
    assert q == preset("a201-khr3hv-inverting").replace(pi=1e-6)
    (tmp_path / "c.toml").write_text("[sensor]\nbogus = 1\n")
    with pytest.raises(ValueError, match="c.toml.*bogus"):
        fit.load_sensor_toml(tmp_path / "c.toml")
    (tmp_path / "d.toml").write_text("r0 = -5.0\n")
    with pytest.raises(ValueError, match="r0 = -5.0 is out of range"):
        fit.load_sensor_toml(tmp_path / "d.toml")


def test_bad_inputs(tmp_path):
    d = fit.FitData("static", np.array([0.0, 1.0]), np.array([0.4, 0.5]))
    with pytest.raises(ValueError, match="need more than 3"):
        fit.fit(d)
    with pytest.raises(ValueError, match="time series"):
        fit.fit(d, free=("ms",))
    with pytest.raises(ValueError, match="fittable"):
        fit.fit(d, free=("young",))
    p = tmp_path / "x.csv"
    p.write_text("f,v\n1,2\n")
    with pytest.raises(ValueError, match="header"):
        fit.load_data(p)
    p.write_text("force_n,v_out\n-1,0.5\n")
    with pytest.raises(ValueError, match=r"line 2: force_n = -1.0 is out of range"):
        fit.load_data(p)


@pytest.mark.parametrize(
    "col, value, allowed",
    [
        (c, v, a)
        for c, a in (
            ("t_s", "[-1e6, 1e6] s"),
            ("force_n", "[0, 10000] N"),
            ("v_out", "[-50, 50] V"),
        )
        for v in ("nan", "inf", "-inf", "1e300")
    ]
    + [("force_n", "2e4", "[0, 10000] N"), ("v_out", "-51", "[-50, 50] V")],
)
def test_non_finite_or_huge_data_is_named(tmp_path, col, value, allowed):
    rows = [{"t_s": f"{k * 1e-6:g}", "force_n": "1", "v_out": "0.5"} for k in range(6)]
    rows[3][col] = value
    cols = ("t_s", "force_n", "v_out")
    p = tmp_path / "d.csv"
    p.write_text(
        ",".join(cols)
        + "\n"
        + "".join(",".join(r[c] for c in cols) + "\n" for r in rows)
    )
    with pytest.raises(ValueError) as e:
        fit.load_data(p)
    assert str(e.value) == (
        f"d.csv: line 5: {col} = {float(value)!r} is out of range: must be a "
        f"finite number in {allowed}"
    )
    # the Python API checks arrays too, naming the index
    force = np.linspace(0, 10, 6)
    v = fit.model_static(SensorParams(), force)
    v[4] = float(value) if col == "v_out" else 1e300
    with pytest.raises(ValueError, match=r"v_out\[4\] = .* is out of range"):
        fit.fit(fit.FitData("static", force, v))


def test_cli_never_writes_an_undetermined_fit(tmp_path, capsys):
    from khr3hv import cli

    big = tmp_path / "big.csv"
    rows = "".join(f"{f},{0.45 + 0.01 * f}\n" for f in range(7))
    big.write_text("force_n,v_out\n" + rows + "7,1e300\n")
    outs = [tmp_path / "p.toml", tmp_path / "p.json", tmp_path / "p.png"]
    opts = ["--out", str(outs[0]), "--json", str(outs[1]), "--plot", str(outs[2])]
    assert cli.main(["fit", str(big), *opts]) == 2
    err = capsys.readouterr().err
    assert "line 9: v_out = 1e+300 is out of range" in err
    # unloaded readings only: pi and kn are not determined (+-inf errors)
    flat = tmp_path / "flat.csv"
    flat.write_text("force_n,v_out\n" + "".join(f"0,0.45{k}\n" for k in range(6)))
    assert cli.main(["fit", str(flat), *opts]) == 2
    out, err = capsys.readouterr()
    assert "std err" in out  # the report is still shown
    assert "not determined" in err and "std err of pi = inf" in err
    assert "nothing written" in err
    assert not any(p.exists() for p in outs)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.csv", "flat.csv"]


def test_cli_fit_writes_preset_and_plot(tmp_path, capsys):
    from khr3hv import cli

    out, png = tmp_path / "p.toml", tmp_path / "p.png"
    rc = cli.main(
        [
            "fit",
            str(EXAMPLES / "fit_static_synthetic.csv"),
            "--out",
            str(out),
            "--plot",
            str(png),
        ]
    )
    assert rc == 0 and png.stat().st_size > 10_000
    assert "std err" in capsys.readouterr().out
    got = fit.load_sensor_toml(out)
    assert got.r0 == pytest.approx(1.5e6, rel=0.01)
    assert (
        cli.main(["fit", str(EXAMPLES / "fit_static_synthetic.csv"), "--out", str(out)])
        == 2
    )  # never overwrites


def _time_series_with(tmp_path, name, t_of):
    src = (EXAMPLES / "fit_dynamic_synthetic.csv").read_text().splitlines()
    rows = [s for s in src if s and s[0].isdigit()]
    out = ["t_s,force_n,v_out"]
    for i, r in enumerate(rows):
        t, f, v = r.split(",")
        out.append(f"{t_of(i, float(t)):.9g},{f},{v}")
    p = tmp_path / name
    p.write_text("\n".join(out) + "\n")
    return p


@pytest.mark.parametrize(
    ("name", "t_of"),
    [
        ("milliseconds.csv", lambda i, t: t * 1e3),  # t_s in ms: 1000 x the span
        ("one_huge_time.csv", lambda i, t: 9e5 if i == 299 else t),
    ],
)
def test_time_series_work_is_bounded_by_the_data_length(
    tmp_path, monkeypatch, name, t_of
):
    # a slow or stiff series costs at most SUBSTEPS_MAX steps per sample and
    # MAX_NFEV evaluations per free field (and its Jacobian's): counted, not timed
    path = _time_series_with(tmp_path, name, t_of)
    d = fit.load_data(path)
    n, omega = fit.model_steps(SensorParams(), d.t, d.force)
    assert omega * np.diff(d.t).max() > 1e3 and n.max() == fit.SUBSTEPS_MAX
    calls = []
    step = fit._linear_step
    monkeypatch.setattr(fit, "_linear_step", lambda *a: calls.append(1) or step(*a))
    res = fit.fit(d, free=("r0", "pi"))
    assert res.not_finite() is None
    bound = fit.MAX_NFEV * 2 * (2 + 1) * fit.SUBSTEPS_MAX * (len(d.t) - 1)
    assert 0 < len(calls) <= bound


def test_stiff_candidate_costs_no_more_than_the_cap(monkeypatch):
    # the 4-row series that made an RK4 model take minutes
    t = np.array([0.0, 0.001, 0.002, 0.003])
    force = np.array([1.5, 2.197, 1.0, 1.0])
    stiff = SensorParams(ms=1e-8, bs=0.5)
    n, omega = fit.model_steps(stiff, t, force)
    assert omega > 1e7 and list(n) == [fit.SUBSTEPS_MAX] * 3
    v = fit.model_dynamic(stiff, t, force)
    # a film that fast is at rest at every sample: the static readout
    assert v[1:] == pytest.approx(fit.model_static(stiff, force[1:]), abs=1e-5)


def test_dynamic_model_against_scipy():
    from scipy.integrate import solve_ivp

    from khr3hv.sensor import readout

    d = fit.load_data(EXAMPLES / "fit_dynamic_synthetic.csv")
    p = SensorParams(**_truth(EXAMPLES / "fit_dynamic_synthetic.csv"))

    def rhs(tt, y):
        f = np.interp(tt, d.t, d.force)
        return [y[1], (f - p.bs * y[1] - p.ks * y[0] - p.kn * y[0] ** 3) / p.ms]

    ref = solve_ivp(
        rhs,
        (d.t[0], d.t[-1]),
        [0.0, 0.0],
        t_eval=d.t,
        method="DOP853",
        rtol=1e-10,
        atol=1e-15,
        max_step=1e-6,
    )
    v_ref = readout(p, ref.y[0])["V_out"]
    # 0.1 mV: 30 x below the example's 3 mV noise
    assert np.abs(fit.model_dynamic(p, d.t, d.force) - v_ref).max() < 1e-4
