"""Sweeps run: batch = single runs, diverged simulations isolated, resume
after SIGKILL, signals, locks, the Ray backend, summary and plots."""

import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pyarrow.parquet as pq
import pytest
from _sweeps import SPEC, plan, same_table, write

from khr3hv import episode, sweep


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
    while not marker.exists():
        assert proc.poll() is None, proc.stderr.read()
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
    rc = proc.wait()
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
    cmd = [sys.executable, "-m", "khr3hv", *sweep_cmd(spec, out)]
    r = subprocess.run(cmd, capture_output=True, text=True)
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
    cmd = [sys.executable, "-m", "khr3hv", *sweep_cmd(spec, out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    while not (out / "chunks" / "chunk-000000.parquet").exists():
        assert proc.poll() is None, proc.stderr.read().decode()
        time.sleep(0.02)
    proc.send_signal(sig)
    rc = proc.wait()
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
        assert proc.wait() == 128 + signal.SIGTERM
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
