"""Reading a khr3hv recording.rrd back (Rerun's own reader, a loopback-only
server): the logged arrays, the resolved scenario and the metrics rebuilt
from them. Shared by `khr3hv inspect` and the analyzer's load_rrd."""

from __future__ import annotations

import json
import math
import os
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

from khr3hv.recording import entities as E


class RecordingError(ValueError):
    """A recording that cannot be read as a khr3hv run."""


# why a file that looks like a recording may not be readable
_INCOMPLETE = (
    "not a khr3hv recording, or an incomplete one (truncated, corrupt, or "
    "from a run that was killed)"
)


def _check_file(path: Path) -> None:
    if path.is_dir():
        raise RecordingError(
            f"recording {str(path)!r} is a directory: pass its recording.rrd"
        )
    if not path.is_file():
        if path.exists():  # a FIFO, a device (/dev/null, /dev/zero), a socket
            raise RecordingError(
                f"recording {str(path)!r} is not a regular file: pass a .rrd file"
            )
        raise RecordingError(f"recording {str(path)!r} does not exist")
    try:
        with open(path, "rb") as f:
            head = f.read(4)
    except OSError as e:
        raise RecordingError(
            f"recording {str(path)!r} cannot be read: {e.strerror}"
        ) from None
    if not head:
        raise RecordingError(f"recording {str(path)!r} is empty: {_INCOMPLETE}")
    if not head.startswith(b"RRF"):
        hint = ""
        if path.suffix.lower() == ".toml":
            hint = "; a scenario file runs with `khr3hv run FILE`"
        raise RecordingError(
            f"{str(path)!r} is not a Rerun recording (.rrd written by "
            f"`khr3hv run`): it does not start with RRF{hint}"
        )


def _serve(path: Path):
    """A loopback-only server for `path`, and what it logged while loading it
    (Rerun reports a file it cannot load, e.g. a CRC failure, only there)."""
    import rerun.server

    log = tempfile.TemporaryFile()
    saved = os.dup(2)
    os.dup2(log.fileno(), 2)
    try:
        # loopback only: the server's default host is 0.0.0.0
        srv = rerun.server.Server(host="127.0.0.1", datasets={"runs": [str(path)]})
    finally:
        os.dup2(saved, 2)
        os.close(saved)
    log.seek(0)
    text = re.sub(r"\x1b\[[0-9;]*m", "", log.read().decode("utf-8", "replace"))
    log.close()
    why = []
    for line in text.splitlines():
        failed = line.partition("Failed loading file ")[2]
        if failed:
            why.append(failed.split(": ", 1)[1] if ": " in failed else failed)
        elif line.strip():
            print(line, file=sys.stderr)  # anything else is not ours to hide
    return srv, why


def read_frame(path: str | Path):
    """The recording as a pandas DataFrame indexed by sim_time (one row per
    logged time; static data in every row)."""
    from datafusion import col

    path = Path(path)
    _check_file(path)
    srv, why = _serve(path)
    try:
        client = srv.client()
        ds = client.get_dataset("runs")
        try:
            df = ds.reader(index=E.TIMELINE)
            # the 3-D scene is not needed for the metrics: leave its columns out
            keep = [n for n in df.schema().names if not n.startswith(f"/{E.WORLD}")]
            return df.select(*[col(n) for n in keep]).to_pandas()
        except Exception as e:  # the reader's errors have no common type
            reason = "; ".join(why) or str(e).strip().splitlines()[0][:160]
            if f"Index '{E.TIMELINE}' does not exist" in reason:
                reason = f"no {E.TIMELINE} timeline"
            raise RecordingError(
                f"recording {str(path)!r} cannot be read ({reason}): {_INCOMPLETE}"
            ) from None
    finally:
        srv.shutdown()


def _name(entity: str, comp: str = "Scalars:scalars") -> str:
    """The reader's column of an entity's component."""
    return f"/{entity}:{comp}"


def _col(df, entity: str, comp: str = "Scalars:scalars"):
    name = _name(entity, comp)
    if name not in df.columns:
        raise RecordingError(f"recording has no {entity!r} ({name}): {_INCOMPLETE}")
    return df[name]


def arrays(df) -> tuple[dict[str, np.ndarray], dict]:
    """Per-tick arrays (as ticks.Recorder.arrays names them), and the
    scenario, from a recording's frame."""
    sc_col = _col(df, E.SCENARIO, "TextDocument:text")
    try:
        scenario = json.loads(next(v for v in sc_col if v is not None)[0])
        period = float(scenario["adc"]["period"])
    except (StopIteration, TypeError, KeyError, IndexError, ValueError):
        raise RecordingError(
            f"recording's scenario is missing or unreadable: {_INCOMPLETE}"
        ) from None
    if not (math.isfinite(period) and period > 0):
        raise RecordingError(
            f"recording's scenario has adc.period = {period!r}: {_INCOMPLETE}"
        )
    # ticks: rows where the per-tick series are present
    ref = _col(df, E.TORSO_POS)
    rows = ref.notna().to_numpy()
    if not rows.any():
        raise RecordingError(f"recording holds no ticks: {_INCOMPLETE}")
    tick = df[rows]
    ns = tick[E.TIMELINE].to_numpy().astype("timedelta64[ns]").astype(np.int64)
    k = np.rint(ns * 1e-9 / period).astype(np.int64)
    order = np.argsort(k)
    tick, k = tick.iloc[order], k[order]

    def stack(entity, rows_df=tick):
        return np.array([np.asarray(v, np.float64) for v in _col(rows_df, entity)])

    a: dict[str, np.ndarray] = {"k": k, "time": k * period}
    for q in E.FOOT_SERIES:
        a[q] = np.stack([stack(E.foot(s, q))[:, 0] for s in E.SIDES], 1)
    a["foot_x"] = np.stack([stack(E.leg_x(s))[:, 0] for s in E.SIDES], 1)
    a["torso_pos"] = stack(E.TORSO_POS)
    a["torso_zaxis"] = stack(E.TORSO_ZAXIS)
    for q in E.CONTROLLER_STATE:
        a[q] = stack(E.controller(q))[:, 0]
    fin = _col(df, E.FINAL_TORSO_POS).dropna()
    a["final_torso_pos"] = np.asarray(fin.iloc[-1], np.float64) if len(fin) else None
    vcol = _name(E.V_REF)
    v = df[vcol].dropna() if vcol in df.columns else []
    scenario["_v_ref"] = float(v.iloc[0][0]) if len(v) else math.nan
    return a, scenario


def metrics(a: dict[str, np.ndarray], *, v_ref: float, period: float) -> dict:
    """episode's ground-truth metrics recomputed from the logged arrays."""
    from khr3hv.episode import Metrics

    m = Metrics(1, v_ref, period)
    alive = np.ones(1, bool)
    for i, k in enumerate(a["k"]):
        m.update(
            int(k),
            k * period,
            a["f_press"][i][None],
            a["V_out"][i][None],
            a["foot_z"][i][None],
            a["torso_pos"][i][None],
            a["torso_zaxis"][i, 2:3],
            alive,
        )
    x_start = a["torso_pos"][:1, 0]
    fin = a["final_torso_pos"]
    x_end = fin[:1] if fin is not None else a["torso_pos"][-1:, 0]
    out = {k: v[0] for k, v in m.finish(x_start, x_end).items()}
    out["touchdowns_s"] = [float(t) for t in m.touchdowns[0]]
    return out


def summarize(path: str | Path) -> tuple[dict, dict[str, np.ndarray], dict]:
    """(summary like summary.json's metric fields, arrays, scenario)."""
    from khr3hv.scenario import summary_from_metrics

    df = read_frame(path)
    try:
        a, scenario = arrays(df)
    except RecordingError as e:
        raise RecordingError(f"{str(path)!r}: {e}") from None
    period = float(scenario["adc"]["period"])
    m = metrics(a, v_ref=scenario.pop("_v_ref"), period=period)
    s = {"scenario": scenario, **summary_from_metrics(m)}
    s["ticks"] = len(a["k"])
    s["step_durations_s"] = [float(x) for x in np.diff(m["touchdowns_s"])]
    return s, a, scenario
