"""Sweeps planned: spec expansion and hashing, validation and its one-line
errors, the files a spec names."""

import re
import sys

import pytest
from _sweeps import SPEC, TINY, plan, sweep_error, write

from khr3hv import sweep


def test_grid_expansion():
    p = plan(SPEC)
    assert p.params == ["terrain.stiffness", "controller.v_ref"]
    # product in spec order, last field fastest
    assert p.points == [
        {"terrain.stiffness": 5e3, "controller.v_ref": 0.7},
        {"terrain.stiffness": 5e3, "controller.v_ref": 0.8},
        {"terrain.stiffness": 1e5, "controller.v_ref": 0.7},
        {"terrain.stiffness": 1e5, "controller.v_ref": 0.8},
    ]
    assert len(p.episodes) == 8 and p.nchunks == 3
    # every (point, episode) once; common seeds seed + j at every point
    assert sorted((e.point, e.index) for e in p.episodes) == [
        (i, j) for i in range(4) for j in range(2)
    ]
    assert {(e.index, e.seed) for e in p.episodes} == {(0, 5), (1, 6)}
    for e in p.episodes:
        pt = p.points[e.point]
        assert e.config.terrain.stiffness == pt["terrain.stiffness"]
        assert e.config.controller_config.v_ref == pt["controller.v_ref"]
        assert e.config.terrain.kind == "rough" and e.config.duration == 0.5
    # episodes that can share a Batch (same controller config) are adjacent
    keys = [e.key for e in p.episodes]
    assert len({k for k in keys}) == 2 and keys == sorted(keys, key=keys.index)
    assert [e.config.controller_config.v_ref for e in p.episodes[:4]] == [0.7] * 4


def test_random_and_combined_expansion():
    text = """
    episodes_per_point = 1
    [grid]
    sensor.circuit = ["divider", "inverting"]
    [random]
    n = 5
    seed = 3
    terrain.stiffness = { min = 1e3, max = 1e5, log = true }
    adc.bits = { min = 8, max = 12, int = true }
    terrain.preset = { choices = ["smooth-soft", "smooth-hard"] }
    """
    p = plan(text)
    assert len(p.points) == 10
    assert p.params == [
        "sensor.circuit",
        "terrain.stiffness",
        "terrain.preset",  # TOML groups dotted keys by their first part
        "adc.bits",
    ]
    draws = [{k: v for k, v in pt.items() if k != "sensor.circuit"} for pt in p.points]
    assert draws[:5] == draws[5:]  # each grid point crossed with the same draws
    for pt, e in zip(p.points, sorted(p.episodes, key=lambda e: e.point), strict=True):
        assert 1e3 <= pt["terrain.stiffness"] <= 1e5
        assert pt["adc.bits"] in range(8, 13) and isinstance(pt["adc.bits"], int)
        assert e.config.sensor.circuit == pt["sensor.circuit"]
        assert e.config.adc.bits == pt["adc.bits"]
    assert plan(text).points == p.points  # deterministic
    assert plan(text.replace("seed = 3", "seed = 4")).points != p.points


def test_hash_ignores_formatting_not_values():
    a = plan(SPEC)
    b = plan("# comment\n" + SPEC.replace("duration = 0.5", "duration   =   0.5"))
    c = plan(SPEC.replace("0.8]", "0.85]"))
    assert a.sha256 == b.sha256 != c.sha256


@pytest.mark.parametrize(
    "change, field",
    [
        ("episodes_per_point = 0", "episodes_per_point"),
        ("bogus = 1", "bogus"),
        ("[grid]\nterrain.stifness = [1e4]", "terrain.stifness"),
        ("[grid]\nterrain.stiffness = [1e9]", "stiffness"),
        ("[grid]\nterrain.stiffness = 5", "terrain.stiffness"),
        ("[grid]\ncontroller.v_ref = [7.0]", "v_ref"),
        ("[grid]\nsensor.pi = [-1.0]", "pi"),
        ("[grid]\nadc.noise = [-1.0]", "noise"),
        ("[grid]\nrun.duration = [0.0]", "run.duration"),
        ("[grid]\nrun.duration = [0.015]", "whole number of control periods"),
        ("[random]\nn = 2\nrun.duration = {min = 0.5, max = 0.9}", "control periods"),
        ("[base.controller]\nname = 'nope'", "[base.controller] name"),
        ("[base.controller]\nv_rf = 0.7", "v_rf"),
        ("[random]\nn = 2\ncontroller.v_ref = {min = 0.9, max = 0.6}", "v_ref"),
        ("[random]\ncontroller.v_ref = {min = 0.6, max = 0.9}", "random.n"),
        ("[base.terrain]\npreset = 'missing.toml'", "[base.terrain]"),
    ],
)
def test_bad_spec_names_field(change, field):
    text = "episodes_per_point = 1\n" + change
    if change.startswith("episodes_per_point"):
        text = change
    with pytest.raises(sweep.SpecError, match=re.escape(field)):
        plan(text)


def test_bad_spec_cli(tmp_path, capsys):
    from khr3hv import cli

    spec = write(tmp_path, "[grid]\nterrain.stiffness = [1e9]\n")
    rc = cli.main(["sweep", str(spec), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "stiffness" in err and "[10, 1e+06]" in err
    assert not (tmp_path / "o").exists()


def test_terrain_file_relative_to_spec(tmp_path):
    write(tmp_path, 'preset = "smooth-soft"\ndamping = 321.0\n', "ground.toml")
    p = plan("[base.terrain]\npreset = 'ground.toml'\n", tmp_path)
    assert p.episodes[0].config.terrain.damping == 321.0
    (tmp_path / "ground.toml").write_text('preset = "smooth-soft"\ndamping = 1.0\n')
    assert plan("[base.terrain]\npreset = 'ground.toml'\n", tmp_path).sha256 != p.sha256


@pytest.mark.parametrize(
    ("text", "hint"),
    [
        ("episodes_per_pont = 2\n", "(did you mean 'episodes_per_point'?)"),
        ("[grid]\nterrain.stifness = [1e4]\n", "(did you mean 'terrain.stiffness'?)"),
        ("[base.run]\nduraton = 1.0\n", "(did you mean 'duration'?)"),
        ("[base]\nterrain = 'smoth-soft'\n", "(did you mean 'smooth-soft'?)"),
        ("[base]\ncontroller = 'tabel2'\n", "(did you mean 'table2'?)"),
        ("[base.controller]\nv_rf = 0.7\n", "(did you mean 'v_ref'?)"),
        ("[base.sensor]\npads = 'quadd'\n", "(did you mean 'quad'?)"),
        ("[base.adc]\nbitz = 8\n", "(did you mean 'bits'?)"),
    ],
)
def test_mistyped_spec_field_suggests(tmp_path, capsys, text, hint):
    from khr3hv import cli

    spec = write(tmp_path, text)
    assert cli.main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    sweep_error(capsys, hint)
    assert not (tmp_path / "o").exists()


def test_a_file_sweep_does_not_read_is_refused(tmp_path, capsys):
    from khr3hv import cli

    (tmp_path / "run.toml").write_text('name = "x"\n[run]\nduration = 1.0\n')
    (tmp_path / "r.rrd").write_bytes(b"RRF2\0\0\0\0" + bytes(range(200)))
    (tmp_path / "d").mkdir()
    for name, needle in (
        ("run.toml", "a scenario file, not a sweep spec"),
        ("r.rrd", "is a Rerun recording, not a sweep spec"),
        ("d", "is a directory"),
    ):
        argv = ["sweep", str(tmp_path / name), "--out", str(tmp_path / "o")]
        assert cli.main(argv) == 2
        sweep_error(capsys, needle)
    assert not (tmp_path / "o").exists()
    with pytest.raises(SystemExit) as e:
        cli.main(["sweep", "x.toml", "--out", "o", "--backend", "lcal"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("khr3hv sweep: error: argument --backend: invalid choice")
    assert "(did you mean 'local'?)" in err


def test_out_a_file_or_under_one_refused(tmp_path, capsys):
    from khr3hv import cli

    spec = write(tmp_path, TINY)
    f = tmp_path / "afile"
    f.write_text("mine")
    assert cli.main(["sweep", str(spec), "--out", str(f), "--quiet"]) == 2
    sweep_error(capsys, "is a file, not a directory")
    assert cli.main(["sweep", str(spec), "--out", str(f / "sub"), "--quiet"]) == 2
    sweep_error(capsys, "afile' is a file")
    assert cli.main(["sweep", str(spec), "--out", str(tmp_path / "a\0b")]) == 2
    sweep_error(capsys, "NUL byte")
    assert f.read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "spec.toml"]


def test_out_in_a_read_only_directory_refused(tmp_path, read_only_dir, capsys):
    from khr3hv import cli

    spec = write(tmp_path, TINY)
    ro = read_only_dir
    assert cli.main(["sweep", str(spec), "--out", str(ro / "o"), "--quiet"]) == 2
    sweep_error(capsys, "is not writable")
    assert cli.main(["sweep", str(spec), "--out", str(ro), "--quiet"]) == 2
    sweep_error(capsys, "is not writable")
    assert list(ro.iterdir()) == []


def test_write_failure_is_an_error(tmp_path, monkeypatch, capsys):
    # a read-only file system, which root meets too
    from khr3hv import cli

    def denied(path, write):
        raise PermissionError(13, "Permission denied", str(path))

    from khr3hv.sweep import execute, store

    monkeypatch.setattr(store, "atomic_write", denied)
    monkeypatch.setattr(execute, "atomic_write", denied)
    spec = write(tmp_path, TINY)
    assert cli.main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    sweep_error(capsys, "cannot write --out", "Permission denied")


def test_non_utf8_spec_refused(tmp_path, capsys):
    from khr3hv import cli

    spec = tmp_path / "spec.toml"
    spec.write_bytes(b"[base]\nrun.duration = 0.1 # \xff\n")
    assert cli.main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    sweep_error(capsys, "spec.toml: not UTF-8 text (byte 28)")
    assert not (tmp_path / "o").exists()


def test_huge_grid_refused_before_it_is_built(monkeypatch):
    # 1e10 points: building them first took 38 s and then ran out of memory;
    # refused from the axis lengths before a single point is resolved
    plan_mod = sys.modules["khr3hv.sweep.plan"]
    real, calls = plan_mod._scenario, []

    def resolve(base, point, base_dir):
        assert not point, "a point was resolved"  # the base alone is checked
        calls.append(1)
        return real(base, point, base_dir)

    monkeypatch.setattr(plan_mod, "_scenario", resolve)
    fields = ["run.seed", "controller.v_ref", "run.perturb_xy", "run.perturb_yaw"]
    fields += [
        "adc.noise",
        "run.duration",
        "sensor.pi",
        "sensor.r0",
        "sensor.rm",
        "adc.bits",
    ]
    text = "[grid]\n" + "".join(f"{f} = {list(range(1, 11))}\n" for f in fields)
    with pytest.raises(sweep.SpecError, match=r"10000000000 points \(10 x 10 x "):
        plan(text)
    # 1,000 x 1,000 planned silently for a minute: refused, naming the limit
    big = "[grid]\n" + "".join(
        f"{f} = {[0.5 + i * 1e-4 for i in range(1000)]}\n"
        for f in ("controller.v_ref", "adc.noise")
    )
    with pytest.raises(sweep.SpecError, match=r"1000000 points .* <= 100000"):
        plan(big)
    # the episode limit still holds for points within the point limit
    many = "episodes_per_point = 1000\n[grid]\n" + "".join(
        f"{f} = {list(range(1, n))}\n"
        for f, n in (("run.seed", 102), ("adc.bits", 101))
    )
    with pytest.raises(sweep.SpecError, match=r"10100000 episodes: must be <= "):
        plan(many)


def test_swept_files_are_relative_to_the_spec(tmp_path, monkeypatch):
    """A terrain or sensor file named in [grid] is the spec's neighbour, as
    in [base], wherever the sweep is started from."""
    d = tmp_path / "specs"
    d.mkdir()
    write(d, 'preset = "smooth-soft"\ndamping = 321.0\n', "ground.toml")
    write(d, 'base = "a201-khr3hv"\nr0 = 2.0e6\n', "fit.toml")
    spec = write(
        d,
        "[grid]\nterrain.preset = ['ground.toml', 'smooth-hard']\n"
        "sensor.preset = ['fit.toml']\n",
    )
    other = tmp_path / "elsewhere"
    other.mkdir()
    write(other, 'preset = "smooth-soft"\ndamping = 5.0\n', "ground.toml")
    monkeypatch.chdir(other)
    p = sweep.load_spec(spec)
    damping = {e.point: e.config.terrain.damping for e in p.episodes}
    assert damping[0] == 321.0 and damping[1] == 750.0
    assert all(e.config.sensor.r0 == 2.0e6 for e in p.episodes)


def test_hash_covers_nested_preset_files(tmp_path):
    write(tmp_path, 'preset = "b.toml"\n', "a.toml")
    write(tmp_path, 'preset = "smooth-soft"\ndamping = 100.0\n', "b.toml")
    spec = write(tmp_path, "[base.terrain]\npreset = 'a.toml'\n")
    p = sweep.load_spec(spec)
    write(tmp_path, 'preset = "smooth-soft"\ndamping = 999.0\n', "b.toml")
    q = sweep.load_spec(spec)
    assert p.episodes[0].config.terrain.damping == 100.0
    assert q.episodes[0].config.terrain.damping == 999.0
    assert p.sha256 != q.sha256  # so the old chunks are not resumed


@pytest.mark.parametrize(
    ("text", "words"),
    [
        (
            "[grid]\nterrain.stiffness = [-1.0]\n",
            "terrain.stiffness = -1.0 is out of range",
        ),
        ("[grid]\nsensor.pi = [-1.0]\n", "= -1.0 is out of range"),
        (
            "[base.run]\nduration = 0.05\n[grid]\nadc.period = [0.01, 0.02]\n",
            "whole number of control periods",
        ),
    ],
)
def test_an_error_a_swept_value_causes_names_its_point(text, words):
    with pytest.raises(sweep.SpecError) as e:
        plan(text)
    msg = str(e.value)
    assert words in msg and "(point {" in msg, msg


def test_seeds_past_the_limit_refused_before_anything_runs():
    with pytest.raises(
        sweep.SpecError, match=r"run\.seed = 2147483647 is out of range: its 2"
    ):
        plan("episodes_per_point = 2\n[base.run]\nseed = 2147483647\n")
    with pytest.raises(sweep.SpecError, match=r"2147483647\]"):
        plan("[base.run]\nseed = 2147483648\n")
    assert plan("[base.run]\nseed = 2147483647\n").episodes[0].seed == 2**31 - 1
