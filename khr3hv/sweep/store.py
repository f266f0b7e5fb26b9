"""A sweep directory: its manifest, lock, resumable Parquet chunks and the
atomic writes that keep every file whole."""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
from collections.abc import Callable
from pathlib import Path
from typing import Any

from khr3hv.fields import number
from khr3hv.sweep.plan import FORMAT, Plan, SpecError

MANIFEST = "sweep.json"
CHUNK_DIR = "chunks"
EPISODES_FILE = "episodes.parquet"
SUMMARY_FILES = ("summary.parquet", "summary.csv")
LOCK_FILE = ".sweep.lock"  # flock held by the running sweep; pid and host in it
METRICS = (
    ("fell", "bool"),
    ("fall_time_s", "float64"),
    ("steps", "int64"),
    ("distance_m", "float64"),
    ("mean_step_s", "float64"),
    ("mean_transit_delay_s", "float64"),
    ("mean_land_speed_m_s", "float64"),
    ("peak_force_l_n", "float64"),
    ("peak_force_r_n", "float64"),
    ("diverged", "bool"),
    ("warned", "bool"),
    ("error", "string"),  # a controller's fault ("" none); such a run diverged
)


def param_type(values: list) -> str:
    if all(isinstance(v, bool) for v in values):
        return "bool"
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "int64"
    if all(number(v) for v in values):
        return "float64"
    if all(isinstance(v, str) for v in values):
        return "string"
    return "json"


def param_value(v, kind: str):
    if kind == "float64":
        return float(v)
    if kind == "json":
        return json.dumps(v)
    return v


def episode_schema(p: Plan):
    import pyarrow as pa

    fields = [("point_id", pa.int64()), ("episode", pa.int64()), ("seed", pa.int64())]
    fields += [(n, _pa(param_type([pt[n] for pt in p.points]))) for n in p.params]
    fields += [(m, _pa(t)) for m, t in METRICS]
    return pa.schema(fields)


def _pa(kind: str):
    import pyarrow as pa

    return {
        "bool": pa.bool_(),
        "int64": pa.int64(),
        "float64": pa.float64(),
        "string": pa.string(),
        "json": pa.string(),
    }[kind]


def chunk_table(p: Plan, cols: dict[str, list]):
    import pyarrow as pa

    schema = episode_schema(p)
    data = dict(cols)
    for n in p.params:
        kind = param_type([pt[n] for pt in p.points])
        data[n] = [param_value(p.points[i][n], kind) for i in cols["point_id"]]
    return pa.table({f.name: data[f.name] for f in schema}, schema=schema)


def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: Path, write: Callable[[Any], None]) -> None:
    """write(file) into a temp file beside path, fsync, os.replace: readers
    see the old file or the whole new one, never a part."""
    tmp = path.parent / f".{path.name}.{os.getpid()}.tmp"
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    _fsync_dir(path.parent)


def write_parquet(path: Path, table) -> None:
    import pyarrow.parquet as pq

    atomic_write(path, lambda f: pq.write_table(table, f))


def chunk_path(out: Path, i: int) -> Path:
    return out / CHUNK_DIR / f"chunk-{i:06d}.parquet"


def check_out(out: Path) -> None:
    """Refuse an --out that cannot be a sweep directory: a NUL byte in it, a
    file, under a file, or in a directory we may not write into."""
    s = str(out)
    if "\0" in s:
        raise SpecError(f"--out {s!r}: a path must not contain a NUL byte")
    try:
        if out.exists() and not out.is_dir():
            raise SpecError(f"--out {s!r} is a file, not a directory")
        parent = out
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
        if not parent.is_dir():
            raise SpecError(f"--out {s!r}: {str(parent)!r} is a file, not a directory")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise SpecError(f"--out {s!r}: {str(parent)!r} is not writable")
    except OSError as e:
        raise SpecError(f"--out {s!r}: {e.strerror}") from None


def prepare_dir(out: Path, p: Plan, spec_text: str) -> None:
    """Create DIR for this spec, or accept it if it holds the same spec;
    refuse a DIR with another spec or with files that are not a sweep's."""
    check_out(out)
    man = out / MANIFEST
    if man.exists():
        try:
            old = json.loads(man.read_text())
        except (OSError, ValueError) as e:
            raise SpecError(f"{man} is unreadable ({e}); use a new --out") from None
        if old.get("spec_sha256") != p.sha256:
            raise SpecError(
                f"--out {str(out)!r} holds a sweep of a different spec "
                f"(hash {str(old.get('spec_sha256'))[:12]}, this spec "
                f"{p.sha256[:12]}); rerun with the original spec to resume, or "
                "choose a new --out"
            )
        return
    _refuse_foreign(out)
    (out / CHUNK_DIR).mkdir(parents=True, exist_ok=True)
    atomic_write(out / "spec.toml", lambda f: f.write(spec_text.encode()))
    manifest = {
        "format": FORMAT,
        "spec_sha256": p.sha256,
        "episodes": len(p.episodes),
        "points": len(p.points),
        "chunk_size": p.chunk_size,
        "chunks": p.nchunks,
        "params": p.params,
        "spec": p.spec,
    }
    # the manifest goes last: its presence marks the directory as ours
    atomic_write(man, lambda f: f.write(json.dumps(manifest, indent=1).encode()))


def _foreign(out: Path) -> bool:
    """out holds something and no manifest: not (yet) a sweep directory. Our
    lock file, our temp files and an empty chunks/ (a sweep killed while
    creating the directory) do not count."""
    if not out.is_dir() or (out / MANIFEST).exists():
        return False
    for e in out.iterdir():
        if e.is_symlink() or not (e.is_file() or e.is_dir()):
            return True
        if e.name == LOCK_FILE or (e.name.endswith(".tmp") and _our_tmp(e.name)):
            continue
        if e.name == CHUNK_DIR and e.is_dir() and not any(e.iterdir()):
            continue
        return True
    return False


def _refuse_foreign(out: Path) -> None:
    if _foreign(out):
        raise SpecError(
            f"--out {str(out)!r} exists and is not a sweep directory (no "
            f"{MANIFEST}); refusing to write into it: choose a new or empty --out"
        )


@contextlib.contextmanager
def locked(out: Path):
    """Hold out/LOCK_FILE (flock) while the block runs: a second sweep on the
    same directory is refused, naming the holder's pid. The kernel drops the
    lock when its process dies, SIGKILL included, so a lock never goes stale."""
    check_out(out)
    lock = out / LOCK_FILE
    if not lock.is_file():
        _refuse_foreign(out)  # before a lock file is written into it
        out.mkdir(parents=True, exist_ok=True)
    fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            who = os.pread(fd, 200, 0).decode(errors="replace").split()
            pid = f"pid {who[0]}" if who else "pid unknown"
            if len(who) > 1 and who[1] != socket.gethostname():
                pid += f" on {who[1]}"
            raise SpecError(
                f"--out {str(out)!r} is busy: another sweep ({pid}) is running "
                "in it; wait for it to end, or choose another --out"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()} {socket.gethostname()}\n".encode(), 0)
        _refuse_foreign(out)  # again, now that no sweep can be changing it
        yield
    finally:
        os.close(fd)


def _our_tmp(name: str) -> bool:
    """An atomic_write temp name of a file prepare_dir writes."""
    return any(
        name.startswith(f".{n}.") and name[len(n) + 2 : -4].isdigit()
        for n in ("spec.toml", MANIFEST)
    )


def remove_stale_tmp(out: Path) -> None:
    """Remove the temp files of killed sweeps (atomic_write's, never renamed,
    so incomplete). Only the lock holder calls it: no other sweep is writing."""
    names = ("spec.toml", MANIFEST, EPISODES_FILE, *SUMMARY_FILES)
    stale = [f for n in names for f in out.glob(f".{n}.*.tmp")]
    stale += (out / CHUNK_DIR).glob(".chunk-*.tmp")
    for tmp in stale:
        tmp.unlink(missing_ok=True)


def chunk_fault(path: Path, p: Plan, i: int) -> str | None:
    """Why a finished chunk file cannot be used (unreadable, truncated,
    empty, or not the episodes chunk i holds), or None."""
    import pyarrow.parquet as pq

    try:
        t = pq.read_table(path, columns=["point_id", "episode"])
    except Exception as e:  # pyarrow's ArrowInvalid and OSError alike
        return f"unreadable ({type(e).__name__})"
    want = [(e.point, e.index) for e in p.chunk(i)]
    got = list(zip(t["point_id"].to_pylist(), t["episode"].to_pylist(), strict=True))
    if got != want:
        return f"holds {len(got)} of its {len(want)} episodes, or others"
    return None


def pending_chunks(out: Path, p: Plan, warn=None) -> list[int]:
    """The chunks still to run. A finished chunk that cannot be used (a
    truncated or emptied file) is the sweep's own data: it is renamed
    `*.parquet.bad` (kept for a look, never read) and run again; warn(msg)
    hears of each."""
    remove_stale_tmp(out)
    todo = []
    for i in range(p.nchunks):
        path = chunk_path(out, i)
        if not path.exists():
            todo.append(i)
            continue
        why = chunk_fault(path, p, i)
        if why is not None:
            bad = path.with_name(path.name + ".bad")
            path.replace(bad)
            if warn is not None:
                warn(f"{path} is {why}: kept as {bad.name}, running it again")
            todo.append(i)
    return todo
