"""Sweeps: spec expansion and validation, batch = single runs, resume after
SIGKILL, diverged simulations isolated, Ray backend, summary and plots."""

import math
import os
import re
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pyarrow.parquet as pq
import pytest

from khr3hv import episode, sweep

SPEC = """
episodes_per_point = 2
chunk_size = 3
[base]
terrain = "non-smooth-soft"
run.duration = 0.5
run.seed = 5
[grid]
terrain.stiffness = [5e3, 1e5]
controller.v_ref = [0.7, 0.8]
"""


def plan(text: str, tmp_path=None):
    import tomllib

    return sweep.plan(tomllib.loads(textwrap.dedent(text)), base_dir=tmp_path or ".")


def write(tmp_path, text, name="spec.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def same_table(a, b) -> bool:
    """Equal schema and values, NaN equal to NaN (Table.equals says no)."""
    if a.schema != b.schema or a.num_rows != b.num_rows:
        return False
    for c in a.column_names:
        x, y = a[c].to_pylist(), b[c].to_pylist()
        for u, v in zip(x, y, strict=True):
            nan = isinstance(u, float) and math.isnan(u)
            if not (u == v or (nan and isinstance(v, float) and math.isnan(v))):
                return False
    return True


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


def test_batch_equals_single_runs():
    # per-simulation models (rough grounds differ in stiffness and seed) and
    # two controller configs in one chunk
    p = plan(
        SPEC.replace("chunk_size = 3", "chunk_size = 5")
        .replace("episodes_per_point = 2", "episodes_per_point = 1")
        .replace("[grid]", "[grid]\nrun.seed = [5, 9]")
    )
    assert len({e.key for e in p.chunk(0)}) == 2
    cols = sweep.run_chunk(p.chunk(0), threads=2)
    for n, e in enumerate(p.chunk(0)):
        one = episode.run(e.config, [e.seed], nthread=1).per_episode()[0]
        assert (cols["point_id"][n], cols["episode"][n]) == (e.point, e.index)
        for m, _ in sweep.METRICS:
            a, b = cols[m][n], one[m]
            assert a == b or (math.isnan(a) and math.isnan(b)), (m, n)
    # different stiffness and seeds give different episodes (v_ref acts only
    # from the first step on)
    assert len(set(cols["peak_force_l_n"][:4])) == 4
    assert sorted(set(cols["seed"])) == [5, 9]


def test_diverging_simulation_isolated():
    p = plan(SPEC.replace("chunk_size = 3", "chunk_size = 4"))
    chunk = p.chunk(0)
    clean = sweep.run_chunk(chunk, threads=2)

    def blow_up(tick):  # NaN velocities in simulation 1 only
        if tick.k == 10:
            tick.batch.bind("qvel")[1, :] = np.nan

    cols = sweep.run_chunk(chunk, threads=2, on_tick=blow_up)
    assert cols["diverged"] == [False, True, False, False]
    assert not clean["diverged"][1]
    for n in (0, 2, 3):
        for m, _ in sweep.METRICS:
            a, b = cols[m][n], clean[m][n]
            assert a == b or (math.isnan(a) and math.isnan(b)), (m, n)
    # its progress is frozen at the last good tick, not NaN
    assert math.isfinite(cols["distance_m"][1])


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    spec = write(d, SPEC)
    res = sweep.run_sweep(
        sweep.load_spec(spec),
        d / "out",
        spec_text=spec.read_text(),
        threads=2,
        progress=False,
    )
    return spec, d / "out", res


def test_outputs(finished):
    spec, out, res = finished
    t = pq.read_table(out / sweep.EPISODES_FILE)
    assert t.num_rows == 8
    assert t.column_names[:5] == [
        "point_id",
        "episode",
        "seed",
        "terrain.stiffness",
        "controller.v_ref",
    ]
    assert t.schema.field("terrain.stiffness").type == "double"
    d = t.to_pydict()
    assert d["point_id"] == [0, 0, 1, 1, 2, 2, 3, 3]
    assert d["seed"] == [5, 6] * 4
    assert d["terrain.stiffness"] == [5e3] * 4 + [1e5] * 4
    s = pq.read_table(out / "summary.parquet").to_pydict()
    assert s["point_id"] == [0, 1, 2, 3] and s["episodes"] == [2] * 4
    assert s["success_rate"] == [1.0] * 4
    np.testing.assert_allclose(s["distance_mean_m"][0], np.mean(d["distance_m"][:2]))
    np.testing.assert_allclose(s["speed_mean_mps"][0], s["distance_mean_m"][0] / 0.5)
    csv = (out / "summary.csv").read_text().splitlines()
    assert len(csv) == 5 and csv[0].startswith('"point_id","terrain.stiffness"')
    text = sweep.format_summary(res["summary"])
    assert "terrain.stiffness" in text and len(text.splitlines()) == 5


def test_rerun_finished_is_noop_and_changed_spec_refused(finished, tmp_path, capsys):
    from khr3hv import cli

    spec, out, _ = finished
    before = {f: f.stat().st_mtime_ns for f in (out / "chunks").iterdir()}
    assert cli.main(["sweep", str(spec), "--out", str(out), "--quiet"]) == 0
    assert {f: f.stat().st_mtime_ns for f in (out / "chunks").iterdir()} == before
    o, err = capsys.readouterr()
    assert err.startswith("khr3hv sweep: nothing left to run: all 8 episodes"), err
    assert "8 episodes (0 run now), 4 points" in o
    other = write(tmp_path, SPEC.replace("0.8]", "0.9]"))
    assert cli.main(["sweep", str(other), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "different spec" in err and "new --out" in err
    # a directory with someone else's files is not written into
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    assert cli.main(["sweep", str(spec), "--out", str(tmp_path / "mine")]) == 2
    assert "not a sweep directory" in capsys.readouterr().err
    assert os.listdir(tmp_path / "mine") == ["notes.txt"]


# A sweep whose second chunk blocks at its third control tick until a signal
# comes, after touching MARKER: the signal lands mid-chunk however loaded the
# machine is.
BLOCKING_SWEEP = """
import sys, time
from khr3hv import cli, sweep

marker, argv = sys.argv[1], sys.argv[2:]
from khr3hv.sweep import execute

real, calls = execute.run_chunk, []

def tick(t):
    if t.k == 2:
        open(marker, "w").close()
        while True:
            time.sleep(0.01)

def run_chunk(episodes, threads=1, *, on_tick=None):
    calls.append(1)
    return real(episodes, threads, on_tick=tick if len(calls) == 2 else on_tick)

execute.run_chunk = run_chunk
sys.exit(cli.main(argv))
"""


def sweep_cmd(spec, out):
    return ["sweep", str(spec), "--out", str(out), "--threads", "1", "--quiet"]


def start_blocking_sweep(tmp_path, spec, out):
    """A sweep subprocess that has written chunk 0 and is inside chunk 1."""
    marker = tmp_path / "in-chunk-1"
    proc = subprocess.Popen(
        [sys.executable, "-c", BLOCKING_SWEEP, str(marker), *sweep_cmd(spec, out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 240
    while not marker.exists():
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline, "the sweep never reached chunk 1"
        time.sleep(0.02)
    return proc


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT, signal.SIGTERM])
def test_resume_after_kill(finished, tmp_path, sig):
    spec, ref_out, _ = finished
    out = tmp_path / "out"
    proc = start_blocking_sweep(tmp_path, spec, out)
    # as if it had been writing a chunk when it died
    (out / "chunks" / ".chunk-000001.parquet.99999.tmp").write_bytes(b"PAR1")
    proc.send_signal(sig)
    rc = proc.wait(timeout=60)
    err = proc.stderr.read()
    assert rc == (-sig if sig == signal.SIGKILL else 128 + sig), err
    assert "Traceback" not in err
    if sig != signal.SIGKILL:
        assert f"interrupted ({signal.Signals(sig).name})" in err
        assert "run the same command again to resume" in err
    done = sorted((out / "chunks").glob("chunk-*.parquet"))
    assert [f.name for f in done] == ["chunk-000000.parquet"]
    kept = {f.name: f.read_bytes() for f in done}
    stamps = {f.name: f.stat().st_mtime_ns for f in done}
    assert not (out / sweep.EPISODES_FILE).exists()
    cmd = [sys.executable, "-m", "khr3hv.cli", *sweep_cmd(spec, out)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    # finished chunks were neither redone nor lost
    for name, data in kept.items():
        assert (out / "chunks" / name).read_bytes() == data
        assert (out / "chunks" / name).stat().st_mtime_ns == stamps[name]
    a = pq.read_table(out / sweep.EPISODES_FILE)
    b = pq.read_table(ref_out / sweep.EPISODES_FILE)
    keys = list(zip(a["point_id"].to_pylist(), a["episode"].to_pylist(), strict=True))
    assert len(keys) == len(set(keys)) == 8
    assert same_table(a, b)
    assert not list((out / "chunks").glob(".*tmp"))


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_exit_code_wherever_it_lands(finished, tmp_path, sig):
    """Sent when chunk 0 appears (no hook): the sweep stops with 128 + sig
    and a message, unless the machine was so slow to deliver it that the
    sweep had finished (then 0, or killed by it while the interpreter
    exits, where the default handlers are back)."""
    spec, _, _ = finished
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "khr3hv.cli", *sweep_cmd(spec, out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 240
    while not (out / "chunks" / "chunk-000000.parquet").exists():
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline
        time.sleep(0.02)
    proc.send_signal(sig)
    rc = proc.wait(timeout=120)
    err = proc.stderr.read().decode()
    if not ((out / sweep.EPISODES_FILE).exists() and rc in (0, -sig)):
        assert rc == 128 + sig, err
        assert "interrupted" in err and "Traceback" not in err, err
    assert not list((out / "chunks").glob(".*tmp"))


def test_second_sweep_on_a_busy_directory_refused(finished, tmp_path, capsys):
    from khr3hv import cli

    spec, ref_out, _ = finished
    out = tmp_path / "out"
    proc = start_blocking_sweep(tmp_path, spec, out)
    try:
        live = out / "chunks" / ".chunk-000001.parquet.12345.tmp"
        live.write_bytes(b"PAR1 being written")
        before = {f.name: f.stat().st_mtime_ns for f in (out / "chunks").iterdir()}
        assert cli.main(sweep_cmd(spec, out)) == 2
        err = capsys.readouterr().err
        assert "is busy" in err and f"pid {proc.pid}" in err, err
        # the live sweep's files, its temp chunk included, are untouched
        after = {f.name: f.stat().st_mtime_ns for f in (out / "chunks").iterdir()}
        assert after == before
        assert (out / sweep.LOCK_FILE).read_text().split()[0] == str(proc.pid)
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 128 + signal.SIGTERM
    # its lock went with it: the next sweep holds it, cleans and finishes
    assert cli.main(sweep_cmd(spec, out)) == 0
    assert not live.exists()
    a = pq.read_table(out / sweep.EPISODES_FILE)
    assert same_table(a, pq.read_table(ref_out / sweep.EPISODES_FILE))


def test_lock_held_by_another_process(tmp_path, capsys):
    """Any process holding the lock file makes the directory busy; a new
    directory gets the lock before anything else is written into it."""
    import fcntl

    from khr3hv import cli

    spec = write(tmp_path, SPEC)
    out = tmp_path / "new"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import fcntl, os, sys, time\n"
            "os.mkdir(sys.argv[1])\n"
            "fd = os.open(sys.argv[1] + '/' + sys.argv[2], os.O_RDWR | os.O_CREAT)\n"
            "fcntl.flock(fd, fcntl.LOCK_EX)\n"
            "print('locked', flush=True)\n"
            "time.sleep(120)\n",
            str(out),
            sweep.LOCK_FILE,
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline() == "locked\n"
        assert cli.main(sweep_cmd(spec, out)) == 2
        err = capsys.readouterr().err
        assert "is busy" in err and "pid unknown" in err
        assert os.listdir(out) == [sweep.LOCK_FILE]
    finally:
        holder.kill()
        holder.wait()
    # free again: flock says so, the file's presence does not matter
    fd = os.open(out / sweep.LOCK_FILE, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    os.close(fd)


def test_stale_temp_files_removed_only_under_the_lock(tmp_path):
    p = plan("[base]\nrun.duration = 0.05\n")
    out = tmp_path / "out"
    with sweep.locked(out):
        sweep.prepare_dir(out, p, "")
    stale = [
        out / "chunks" / ".chunk-000000.parquet.4242.tmp",
        out / f".{sweep.EPISODES_FILE}.4242.tmp",
    ]
    for f in stale:
        f.write_bytes(b"x")
    with sweep.locked(out):
        assert sweep.pending_chunks(out, p) == [0]
    assert not any(f.exists() for f in stale)
    # a directory a killed sweep left before its manifest is still ours
    other = tmp_path / "other"
    (other / "chunks").mkdir(parents=True)
    (other / sweep.LOCK_FILE).write_text("1 host\n")
    (other / ".spec.toml.77.tmp").write_text("half")
    sweep.run_sweep(p, other, progress=False)
    assert sorted(os.listdir(other / "chunks")) == ["chunk-000000.parquet"]
    assert not (other / ".spec.toml.77.tmp").exists()


def test_sweep_plot(finished, capsys):
    from khr3hv import cli

    _, out, _ = finished
    assert cli.main(["sweep-plot", str(out)]) == 0
    for m in ("success_rate", "speed_mean_mps"):
        f = out / "plots" / f"{m}.png"
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert cli.main(["sweep-plot", str(out), "--metrics", "nope"]) == 2
    assert "nope" in capsys.readouterr().err
    # the plots exist now: a second run refuses and leaves them, unless --force
    before = {f: f.stat().st_mtime_ns for f in (out / "plots").iterdir()}
    capsys.readouterr()
    assert cli.main(["sweep-plot", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("khr3hv sweep-plot: error: ") and "\n" not in err, err
    assert "already holds success_rate.png, speed_mean_mps.png" in err
    assert "--force" in err
    assert {f: f.stat().st_mtime_ns for f in (out / "plots").iterdir()} == before
    assert cli.main(["sweep-plot", str(out), "--force"]) == 0
    assert cli.main(["sweep-plot", str(out), "--metrics", "succes_rate"]) == 2
    assert "(did you mean 'success_rate'?)" in capsys.readouterr().err
    assert cli.main(["sweep-plot", str(out), "--x", "controller.vref"]) == 2
    assert "(did you mean 'controller.v_ref'?)" in capsys.readouterr().err


def test_sweep_plot_refuses_what_is_not_a_finished_sweep(tmp_path, capsys):
    from khr3hv import cli

    (tmp_path / "f.toml").write_text("x = 1\n")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "sweep.json").write_text("{not json")
    (bad / "summary.parquet").write_bytes(b"PAR1 not really")
    cases = [
        (tmp_path / "none", "does not exist"),
        (tmp_path / "f.toml", "is a file"),
        (tmp_path, "is not a sweep directory"),
        (bad, "is not a khr3hv sweep manifest"),
    ]
    for d, needle in cases:
        assert cli.main(["sweep-plot", str(d)]) == 2, d
        err = capsys.readouterr().err.strip()
        assert err.startswith("khr3hv sweep-plot: error: ") and "\n" not in err, err
        assert needle in err, err
    (bad / "sweep.json").write_text('{"params": []}')
    assert cli.main(["sweep-plot", str(bad)]) == 2
    assert "is not a readable Parquet table" in capsys.readouterr().err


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
    _sweep_error(capsys, hint)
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
        _sweep_error(capsys, needle)
    assert not (tmp_path / "o").exists()
    with pytest.raises(SystemExit) as e:
        cli.main(["sweep", "x.toml", "--out", "o", "--backend", "lcal"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("khr3hv sweep: error: argument --backend: invalid choice")
    assert "(did you mean 'local'?)" in err


@pytest.mark.slow  # ~20 s, mostly starting Ray
def test_ray_backend_same_table(finished, tmp_path):
    import ray  # in the test extra: missing, the test fails

    spec, ref_out, _ = finished
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        _node_ip_address="127.0.0.1",
    )
    try:
        res = sweep.run_sweep(
            sweep.load_spec(spec),
            tmp_path / "out",
            spec_text=spec.read_text(),
            threads=1,
            backend="ray",
            progress=False,
        )
    finally:
        ray.shutdown()
    assert same_table(res["episodes"], pq.read_table(ref_out / sweep.EPISODES_FILE))
    assert same_table(res["summary"], pq.read_table(ref_out / "summary.parquet"))


TINY = "[base]\nrun.duration = 0.1\n"


def _sweep_error(capsys, *needles):
    err = capsys.readouterr().err.strip()
    assert err.startswith("khr3hv sweep: error: ") and "\n" not in err, err
    for n in needles:
        assert n in err, err


def test_out_a_file_or_under_one_refused(tmp_path, capsys):
    from khr3hv import cli

    spec = write(tmp_path, TINY)
    f = tmp_path / "afile"
    f.write_text("mine")
    assert cli.main(["sweep", str(spec), "--out", str(f), "--quiet"]) == 2
    _sweep_error(capsys, "is a file, not a directory")
    assert cli.main(["sweep", str(spec), "--out", str(f / "sub"), "--quiet"]) == 2
    _sweep_error(capsys, "afile' is a file")
    assert cli.main(["sweep", str(spec), "--out", str(tmp_path / "a\0b")]) == 2
    _sweep_error(capsys, "NUL byte")
    assert f.read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "spec.toml"]


def test_out_in_a_read_only_directory_refused(tmp_path, read_only_dir, capsys):
    from khr3hv import cli

    spec = write(tmp_path, TINY)
    ro = read_only_dir
    assert cli.main(["sweep", str(spec), "--out", str(ro / "o"), "--quiet"]) == 2
    _sweep_error(capsys, "is not writable")
    assert cli.main(["sweep", str(spec), "--out", str(ro), "--quiet"]) == 2
    _sweep_error(capsys, "is not writable")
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
    _sweep_error(capsys, "cannot write --out", "Permission denied")


def test_non_utf8_spec_refused(tmp_path, capsys):
    from khr3hv import cli

    spec = tmp_path / "spec.toml"
    spec.write_bytes(b"[base]\nrun.duration = 0.1 # \xff\n")
    assert cli.main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    _sweep_error(capsys, "spec.toml: not UTF-8 text (byte 28)")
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


def test_out_in_a_directory_we_may_not_write_refused(tmp_path, monkeypatch, capsys):
    # the read-only case as root sees it: os.access says no
    from khr3hv import cli

    spec = write(tmp_path, TINY)
    ro = tmp_path / "ro"
    ro.mkdir()
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, m: real(p, m) and str(p) != str(ro))
    for out in (ro, ro / "o"):
        assert cli.main(["sweep", str(spec), "--out", str(out), "--quiet"]) == 2
        _sweep_error(capsys, "is not writable")
    assert list(ro.iterdir()) == []


@pytest.mark.parametrize("how", ["wrapped", "swallowed"])
def test_signal_a_library_wraps_or_swallows_still_stops(tmp_path, monkeypatch, how):
    """The exit code comes from the signal received, not from the exception
    that reaches the command: an error a library made of it, or none."""
    from khr3hv import cli

    spec = write(
        tmp_path,
        "chunk_size = 1\n[base]\nrun.duration = 0.05\n[grid]\nrun.seed = [1, 2]\n",
    )
    real = sweep.run_chunk

    def run_chunk(episodes, threads=1, *, on_tick=None):
        cols = real(episodes, threads, on_tick=on_tick)
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler raises here
        except KeyboardInterrupt as e:
            if how == "wrapped":
                raise RuntimeError("a library's error") from e
        return cols

    from khr3hv.sweep import execute

    monkeypatch.setattr(execute, "run_chunk", run_chunk)
    out = tmp_path / "out"
    before = signal.getsignal(signal.SIGTERM)
    assert cli.main(sweep_cmd(spec, out)) == 128 + signal.SIGTERM
    # swallowed: the chunk it was in is saved, the next one is not started
    done = sorted(p.name for p in (out / "chunks").glob("chunk-*.parquet"))
    assert done == ([] if how == "wrapped" else ["chunk-000000.parquet"])
    assert signal.getsignal(signal.SIGTERM) == before  # handlers restored


def test_ray_sigterm_handler_taken_back(monkeypatch):
    """ray.init sets a SIGTERM handler that exits 15; the sweep takes the
    signal back so SIGTERM still exits 143."""
    from khr3hv.interrupts import Interrupted, Interrupts

    def ray_handler(signum, frame):
        raise SystemExit(signum)

    with Interrupts() as stop:
        signal.signal(signal.SIGTERM, ray_handler)  # what ray.init does
        Interrupts.reinstall_current()
        with pytest.raises(Interrupted):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
        stop.shield()
    assert stop.code == 128 + signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is not ray_handler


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
        ("[grid]\nterrain.stiffness = [-1.0]\n", "Flat.stiffness = -1.0"),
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
    with pytest.raises(sweep.SpecError, match=r"run\.seed = 2147483647: its 2"):
        plan("episodes_per_point = 2\n[base.run]\nseed = 2147483647\n")
    with pytest.raises(sweep.SpecError, match=r"2147483647\]"):
        plan("[base.run]\nseed = 2147483648\n")
    assert plan("[base.run]\nseed = 2147483647\n").episodes[0].seed == 2**31 - 1


@pytest.mark.parametrize("damage", ["truncate", "empty"])
def test_resume_reruns_a_damaged_chunk_before_any_work(
    finished, tmp_path, capsys, damage
):
    import shutil

    spec, ref_out, _ = finished
    out = tmp_path / "out"
    shutil.copytree(ref_out, out)
    (out / sweep.EPISODES_FILE).unlink()
    bad = out / "chunks" / "chunk-000001.parquet"
    data = bad.read_bytes()
    bad.write_bytes(data[: len(data) // 2] if damage == "truncate" else b"")
    good = (out / "chunks" / "chunk-000000.parquet").stat().st_mtime_ns
    from khr3hv.cli import main

    assert main(sweep_cmd(spec, out)) == 0
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert f"warning: {bad} is unreadable" in err and "running it again" in err
    assert (out / "chunks" / "chunk-000001.parquet.bad").exists()
    # only the damaged chunk ran again; the tables are the undamaged sweep's
    assert (out / "chunks" / "chunk-000000.parquet").stat().st_mtime_ns == good
    a = pq.read_table(out / sweep.EPISODES_FILE)
    assert same_table(a, pq.read_table(ref_out / sweep.EPISODES_FILE))


def _plot_spying(finished, tmp_path, monkeypatch, cls, name, seen, argv=()):
    """sweep-plot a copy of the finished sweep, recording what `seen(args)`
    returns for each call of cls.name (kept as it is)."""
    import shutil

    from khr3hv import cli

    out = tmp_path / "out"
    shutil.copytree(finished[1], out)
    calls = []
    real = getattr(cls, name)

    def spy(self, *a, **k):
        calls.append(seen(a))
        return real(self, *a, **k)

    monkeypatch.setattr(cls, name, spy)
    assert cli.main(["sweep-plot", str(out), "--force", *argv]) == 0
    return calls


def test_sweep_plot_rate_colours_span_zero_to_one(finished, tmp_path, monkeypatch):
    import matplotlib.figure

    clims = _plot_spying(
        finished,
        tmp_path,
        monkeypatch,
        matplotlib.figure.Figure,
        "colorbar",
        lambda a: a[0].get_clim(),
        ["--metrics", "success_rate,speed_mean_mps"],
    )
    rate, speed = clims
    assert rate == (0.0, 1.0)  # every point may succeed: still 0..1, not 0.9..1.1
    assert speed != (0.0, 1.0)


def test_sweep_plot_axes_carry_units_and_log_sampling(finished, tmp_path, monkeypatch):
    import matplotlib.axes

    from khr3hv import sweep_plot

    labels = _plot_spying(
        finished, tmp_path, monkeypatch, matplotlib.axes.Axes, "set_xlabel",
        lambda a: a[0],
    )  # fmt: skip
    assert labels and all(lab == "terrain.stiffness [N/m]" for lab in labels)
    # which fields are drawn on a log axis
    spec = {
        "grid": [["terrain.stiffness", [1e3, 1e4, 1e5]], ["adc.noise", [0, 1, 2]]],
        "random": {"ranges": [["sensor.pi", {"min": 1e-6, "max": 2e-6, "log": True}]]},
    }
    assert sweep_plot._log_fields(spec) == {"terrain.stiffness", "sensor.pi"}
    spec["grid"][0][1] = [1e3, 2e3, 9e4]  # wide but not in equal ratios
    assert sweep_plot._log_fields(spec) == {"sensor.pi"}
    assert sweep_plot._log_fields(None) == set()
