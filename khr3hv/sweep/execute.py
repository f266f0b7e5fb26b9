"""Running a sweep's plan: chunks of episodes in mujoco.batch.Batch (here,
or as Ray tasks), each chunk stored as it finishes, then the combined
tables and the summary."""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

from khr3hv.interrupts import Interrupts
from khr3hv.progress import sweep_progress
from khr3hv.sweep.plan import Episode, Plan, SpecError
from khr3hv.sweep.store import (
    EPISODES_FILE,
    METRICS,
    SUMMARY_FILES,
    atomic_write,
    chunk_path,
    chunk_table,
    locked,
    pending_chunks,
    prepare_dir,
    write_parquet,
)
from khr3hv.sweep.summary import summarize


class SweepWarning(UserWarning):
    """What a sweep ran on through (a damaged chunk it runs again): the
    command prints it, the library only warns."""


def run_chunk(
    episodes: Sequence[Episode], threads: int = 1, *, on_tick=None
) -> dict[str, list]:
    """Run a chunk's episodes, one Batch per batch key: columns of rows in
    the chunk's order. on_tick goes to every episode.run (tests)."""
    from khr3hv import episode

    cols: dict[str, list] = {"point_id": [], "episode": [], "seed": []}
    cols.update({m: [] for m, _ in METRICS})
    groups: dict[str, list[Episode]] = {}
    for e in episodes:
        groups.setdefault(e.key, []).append(e)
    results: dict[int, dict] = {}
    for group in groups.values():
        cfg = dataclasses.replace(
            group[0].config, terrain=[e.config.terrain for e in group]
        )
        seeds = [e.seed for e in group]
        try:
            r = episode.run(cfg, seeds, nthread=threads, on_tick=on_tick)
            rows = r.per_episode()
        except ValueError:
            if len(group) == 1:
                raise
            # models that could not share a Batch after all: one at a time
            rows = []
            for e in group:
                one = dataclasses.replace(e.config, terrain=[e.config.terrain])
                rows += episode.run(
                    one, [e.seed], nthread=threads, on_tick=on_tick
                ).per_episode()
        for e, row in zip(group, rows, strict=True):
            results[id(e)] = row
    for e in episodes:
        row = results[id(e)]
        cols["point_id"].append(e.point)
        cols["episode"].append(e.index)
        cols["seed"].append(e.seed)
        for m, _ in METRICS:
            cols[m].append(row[m])
    return cols


def run_sweep(
    p: Plan,
    out: str | Path,
    *,
    spec_text: str = "",
    threads: int = 0,
    backend: str = "local",
    address: str | None = None,
    progress: bool = True,
    on_tick=None,
) -> dict:
    """Run (or finish) the sweep into out; returns {"episodes": table,
    "summary": table, "ran": episodes run now (0: all were done before)}."""
    out = Path(out)
    # ray: many one-thread tasks fill a cluster; local: one Batch, all cores
    threads = threads or (1 if backend == "ray" else os.cpu_count() or 1)
    with locked(out):
        return _run_locked(
            p, out, spec_text, threads, backend, address, progress, on_tick
        )


def _run_locked(p, out, spec_text, threads, backend, address, progress, on_tick):
    prepare_dir(out, p, spec_text or json.dumps(p.spec))
    todo = pending_chunks(
        out, p, warn=lambda m: warnings.warn(SweepWarning(m), stacklevel=2)
    )
    done = len(p.episodes) - sum(len(p.chunk(i)) for i in todo)
    stream = sys.stderr if progress else open(os.devnull, "w")
    bar = sweep_progress(len(p.episodes), done, stream=stream)
    if todo:
        bar(done, force=True)

    def save(i: int, cols: dict) -> None:
        write_parquet(chunk_path(out, i), chunk_table(p, cols))
        bar(bar.done + len(cols["point_id"]))
        Interrupts.check_current()  # a signal a library swallowed stops here

    try:
        if backend == "local":
            for i in todo:
                Interrupts.check_current()
                save(i, run_chunk(p.chunk(i), threads, on_tick=on_tick))
        elif backend == "ray":
            _run_ray(p, todo, threads, address, save)
        else:
            raise SpecError(f"backend = {backend!r}: allowed: ['local', 'ray']")
    except BaseException:
        bar.close()
        raise
    if todo:
        bar.finish()
    Interrupts.check_current()
    return {**finish(out, p), "ran": len(p.episodes) - done}


def _ray_chunk(episodes, threads):
    return run_chunk(episodes, threads)


def _run_ray(p: Plan, todo: list[int], threads: int, address, save) -> None:
    import ray

    started = not ray.is_initialized()
    if started:
        kw = {} if address else {"_node_ip_address": "127.0.0.1"}  # loopback only
        ray.init(address=address, include_dashboard=False, log_to_driver=False, **kw)
        Interrupts.reinstall_current()  # ray.init sets its own SIGTERM handler
    try:
        total = int(ray.cluster_resources().get("CPU", 1))
        per = max(1, min(threads, total))
        task = ray.remote(_ray_chunk).options(num_cpus=per, max_retries=2)
        refs = {task.remote(p.chunk(i), per): i for i in todo}
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for r in ready:
                save(refs.pop(r), ray.get(r))
    finally:
        if started:
            ray.shutdown()


def finish(out: Path, p: Plan) -> dict:
    """Combine the chunks into episodes.parquet and the per-point summary."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    tables = []
    for i in range(p.nchunks):
        t = pq.read_table(chunk_path(out, i))
        want = [(e.point, e.index) for e in p.chunk(i)]
        got = list(
            zip(t["point_id"].to_pylist(), t["episode"].to_pylist(), strict=True)
        )
        if got != want:
            raise SpecError(
                f"{chunk_path(out, i)} does not hold the episodes this "
                "spec expects; the directory was changed by hand"
            )
        tables.append(t)
    table = pa.concat_tables(tables).sort_by(
        [("point_id", "ascending"), ("episode", "ascending")]
    )
    write_parquet(out / EPISODES_FILE, table)
    summary = summarize(p, table)
    write_parquet(out / SUMMARY_FILES[0], summary)

    def csv(f):
        import pyarrow.csv as pcsv

        pcsv.write_csv(summary, f)

    atomic_write(out / SUMMARY_FILES[1], csv)
    return {"episodes": table, "summary": summary}
