"""Headless batch sweeps: a grid and/or random sample over scenario fields,
episodes run in mujoco.batch.Batch, results in resumable Parquet chunks.

    khr3hv sweep SPEC.toml --out DIR [--threads N] [--backend local|ray]
    khr3hv sweep-plot DIR

plan (spec -> points and episodes), execute (chunks in Batches, here or on
Ray), store (the directory, its lock and Parquet files), summary (per-point
statistics). docs/sweep.md describes the spec, the outputs and the resume
rules; the command line is khr3hv.cli.sweep.
"""

from khr3hv.sweep.execute import SweepWarning, finish, run_chunk, run_sweep
from khr3hv.sweep.plan import (
    DEFAULT_CHUNK,
    FORMAT,
    MAX_EPISODES,
    RANDOM_KEYS,
    TOP_KEYS,
    Episode,
    Plan,
    SpecError,
    load_spec,
    plan,
)
from khr3hv.sweep.store import (
    CHUNK_DIR,
    EPISODES_FILE,
    LOCK_FILE,
    MANIFEST,
    METRICS,
    SUMMARY_FILES,
    atomic_write,
    check_out,
    chunk_path,
    episode_schema,
    locked,
    pending_chunks,
    prepare_dir,
    remove_stale_tmp,
)
from khr3hv.sweep.summary import format_summary, summarize

__all__ = [
    "SweepWarning",
    "CHUNK_DIR",
    "DEFAULT_CHUNK",
    "EPISODES_FILE",
    "FORMAT",
    "LOCK_FILE",
    "MANIFEST",
    "MAX_EPISODES",
    "METRICS",
    "RANDOM_KEYS",
    "SUMMARY_FILES",
    "TOP_KEYS",
    "Episode",
    "Plan",
    "SpecError",
    "atomic_write",
    "check_out",
    "chunk_path",
    "episode_schema",
    "finish",
    "format_summary",
    "load_spec",
    "locked",
    "pending_chunks",
    "plan",
    "prepare_dir",
    "remove_stale_tmp",
    "run_chunk",
    "run_sweep",
    "summarize",
]
