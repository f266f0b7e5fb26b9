"""The run's outputs written by child processes (khr3hv.background): the same
files as written in process, and a child's failure reported to the caller."""

import json
import subprocess
import sys
import time

import numpy as np
import pytest

from khr3hv import background, recording

# [s] a bound on a hang only: far beyond what the children take on any
# machine (seconds), so that a regression fails instead of hanging the suite
HANG = 300.0
RUN = ["run", "--duration", "1", "--terrain", "non-smooth-hard", "--balance", "imu"]


def _run(out, *, in_process: bool):
    # importing Rerun first makes the run write its outputs itself
    pre = "import rerun; " if in_process else ""
    code = (
        f"import sys; {pre}from khr3hv import background; "
        f"print(background.available(), file=sys.stderr); "
        "from khr3hv.cli import main; sys.exit(main(sys.argv[1:]))"
    )
    r = subprocess.run(
        [sys.executable, "-c", code, *RUN, "--quiet", "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    return r.stderr.splitlines()[0]


def test_children_write_what_the_run_writes_itself(tmp_path):
    a, b = tmp_path / "children", tmp_path / "itself"
    assert _run(a, in_process=False) == "True"
    assert _run(b, in_process=True) == "False"
    assert sorted(p.name for p in a.iterdir()) == sorted(p.name for p in b.iterdir())
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    for s in (sa, sb):
        del s["wall_time_s"]
    assert sa == sb
    (ma, xa, _), (mb, xb, _) = (
        recording.summarize(d / "recording.rrd") for d in (a, b)
    )
    assert ma == mb
    assert xa.keys() == xb.keys()
    for k in xa:
        np.testing.assert_array_equal(xa[k], xb[k], err_msg=k)
    # every logged column, the 3-D scene's and the contact arrows (recomputed
    # in the child from the state rows) included
    fa, fb = _frame(a / "recording.rrd"), _frame(b / "recording.rrd")
    assert fa.keys() == fb.keys() and "/world/contacts:Arrows3D:vectors" in fa
    for k in fa:
        assert fa[k] == fb[k], k
    # the children draw on figures laid out ahead (plots.prepare): the
    # same bytes as drawn from scratch
    for f in ("feet.png", "legs_x.png"):
        assert (a / f).stat().st_size > 10_000
        assert (a / f).read_bytes() == (b / f).read_bytes(), f


def _plain(v):
    """A frame cell as nested lists of Python values (NaN as a string)."""
    if isinstance(v, np.ndarray | list | tuple):
        return [_plain(x) for x in v]
    if isinstance(v, float) and v != v:
        return "nan"
    return v.item() if isinstance(v, np.generic) else v


def _frame(path) -> dict[str, list]:
    """Each time-indexed column of a recording, cell by cell (the static
    columns, the geometry, left out)."""
    import rerun.server

    srv = rerun.server.Server(host="127.0.0.1", datasets={"runs": [str(path)]})
    try:
        client = srv.client()  # kept alive while the frame is read
        ds = client.get_dataset("runs")
        df = ds.reader(index="sim_time").to_pandas()
        static = set(ds.reader(index=None).to_pandas().columns)
    finally:
        srv.shutdown()
    # static data repeats in every row: compared once, as the geometry is sent
    keep = [c for c in df.columns if c.startswith("/") and c not in static]
    return {c: [_plain(v) for v in df[c]] for c in keep}


def _arrays(n=50):
    t = np.arange(n) * 0.01
    two = np.ones((n, 2))
    return {"time": t, "f_press": two, "V_out": two, "adc": two, "z": two * 1e-6,
            "foot_x": two}  # fmt: skip


def test_a_childs_exception_is_raised_by_finish(tmp_path):
    bg = background.Background(rerun=False, plots=True)
    try:
        with pytest.raises(FileNotFoundError):
            bg.finish(_arrays(), tmp_path / "missing", plot_kw={"v_ref": 0.7})
    finally:
        bg.close()
    bg = background.Background(rerun=False, plots=True)
    try:
        paths, warnings = bg.finish(_arrays(), tmp_path, plot_kw={"v_ref": 0.7})
    finally:
        bg.close()
    assert [p.name for p in paths] == ["feet.png", "legs_x.png"] and warnings == []
    assert all(p.stat().st_size > 0 for p in paths)


def test_a_child_that_dies_is_one_error(tmp_path):
    bg = background.Background(rerun=False, plots=True)
    try:
        w = bg._workers["figures"]
        w._proc.kill()
        w._proc.join()
        with pytest.raises(background.OutputError, match="died .exit code -9"):
            bg.finish(_arrays(), tmp_path, plot_kw={"v_ref": 0.7})
    finally:
        bg.close()
    assert list(tmp_path.iterdir()) == []


def test_the_figures_child_does_not_wait_for_a_log_never_opened(tmp_path):
    # with both children the figures child imports matplotlib once the log
    # is open; a finish sent to it alone, while the recording child lives
    # on without a log, must wake it
    bg = background.Background(rerun=True, plots=True)
    try:
        w = bg._workers["figures"]
        job = (_arrays(), tmp_path, {"v_ref": 0.7}, ("feet.png", "legs_x.png"))
        w.put(("finish", job, background.NO_TIMEOUT))
        assert w._conn.poll(HANG), "the figures child waits for the log"
        paths, warnings = w.result()
        assert bg._workers["recording"]._proc.is_alive()
    finally:
        bg.close()
    assert [p.name for p in paths] == ["feet.png", "legs_x.png"] and warnings == []


def test_the_children_end_when_their_parent_is_killed(tmp_path):
    # a parent gone without finish() or close() (SIGKILL; os._exit skips the
    # exit handlers that would stop them): their reads see it and they end.
    # Files, not pipes, for the output: the children inherit them
    code = (
        "import os; from khr3hv import background; "
        "bg = background.Background(rerun=True, plots=True); "
        "print(*(w._proc.pid for w in bg._workers.values()), flush=True); "
        "os._exit(0)"
    )
    out, err = tmp_path / "out", tmp_path / "err"
    with open(out, "w") as o, open(err, "w") as e:
        r = subprocess.run([sys.executable, "-c", code], stdout=o, stderr=e)
    pids = [int(p) for p in out.read_text().split()]
    assert r.returncode == 0 and len(pids) == 2, err.read_text()
    for _ in range(int(HANG / 0.1)):  # a bound on a hang, not on speed
        if not any(_running(p) for p in pids):
            break
        time.sleep(0.1)
    assert not any(_running(p) for p in pids)


def _running(pid: int) -> bool:
    """Whether process pid runs (not gone, not a zombie left unreaped)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_without_pandas_rerun_still_builds_the_viewer_layout():
    # the recording child makes pandas unimportable (pyarrow would import
    # it only to check Rerun's lists); the layout, its camera included, must
    # build without a warning and pandas stay out
    code = (
        "import sys, warnings; warnings.simplefilter('error'); "
        "from khr3hv import background; "
        "sys.meta_path.insert(0, background._NoPandas()); "
        "import pyarrow as pa; from khr3hv.recording.layout import blueprint; "
        "import rerun.blueprint as rrb; blueprint(); "
        "e = rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=[1, 2, 3]); "
        "print(e.kind.pa_array.to_pylist(), e.position.pa_array.to_pylist(), "
        "'pandas' in sys.modules, pa.array([1.5, 2.5]).to_pylist())"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [
        "[2]",
        "[[1.0,",
        "2.0,",
        "3.0]]",
        "False",
        "[1.5,",
        "2.5]",
    ]
