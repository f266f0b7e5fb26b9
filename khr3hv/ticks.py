"""Per-tick buffers of one episode: what the figures, the metrics and the
Rerun recording are made of.

`Recorder` is an `episode.run` on_tick hook: it copies one simulation's
values each control tick into lists (cheap), and hands them to a log (a
`recording.RerunLog`, or background's proxy of one) every `flush_ticks`
ticks. Without a log it only buffers: the figures of a `--no-rerun` run
come from its arrays.
"""

from __future__ import annotations

import numpy as np

from khr3hv import robot
from khr3hv.sensor import OUTPUTS

SIDES = robot.SIDES
_Z = OUTPUTS.index("z")


class Recorder:
    """on_tick hook buffering simulation `sim` of a batch.

    arrays() gives name -> (nticks, ...) arrays: time, f_press, z, V_out, adc
    [V], adc_counts, foot_x, foot_z (nticks, 2; left, right), torso_pos,
    torso_zaxis (nticks, 3), xpos (nticks, nbody, 3), xquat (wxyz),
    pad_pos (nticks, 2, 3), phase, stance, steps (nticks,).
    """

    def __init__(
        self,
        *,
        pads: str = "single",
        adc_lsb: float,
        log=None,
        flush_ticks: int = 200,
        sim: int = 0,
        progress=None,
    ):
        self.pads, self.lsb, self.log, self.sim = pads, adc_lsb, log, sim
        self.flush_ticks, self.progress = flush_ticks, progress
        self.buf: dict[str, list] = {}
        self.states: list[np.ndarray] = []  # integration state per tick
        self.sent = 0
        self.batch = None
        self.final_torso_pos: np.ndarray | None = None

    def _setup(self, batch) -> None:
        from khr3hv.episode import sensor_slices

        model = batch.model
        self.batch, self.model = batch, model
        self.xpos, self.xquat = batch.bind("xpos"), batch.bind("xquat")
        self.xmat, self.site_xpos = batch.bind("xmat"), batch.bind("site_xpos")
        self.sdata = batch.bind("sensordata")
        self.torso = model.body(robot.TORSO_BODY).id
        self.feet = [model.body(robot.FOOT_BODIES[s]).id for s in SIDES]
        self.soles = [model.site(robot.SOLE_CENTER_SITES[s]).id for s in SIDES]
        # (2, pads per foot): each foot's pads' z, averaged in one call
        self.zadr = np.array(
            [[a + _Z for a in side] for side in sensor_slices(model, self.pads)]
        )
        if self.log is not None:
            # the simulation's own model (its height field, its fields)
            self.log.static(batch.get_model(self.sim))

    def __call__(self, tick) -> None:
        if self.batch is None:
            self._setup(tick.batch)
        i = self.sim
        b = self.buf
        xpos = self.xpos[i]
        row = {
            "time": tick.t,
            "f_press": tick.f_press[i].copy(),
            "z": self.sdata[i][self.zadr].mean(axis=1),
            "V_out": tick.v_out[i].copy(),
            "adc_counts": tick.adc_counts[i].copy(),
            "xpos": xpos.copy(),
            "xquat": self.xquat[i].copy(),
            "torso_zaxis": self.xmat[i, self.torso, 2::3].copy(),
            "pad_pos": self.site_xpos[i, self.soles].copy(),
            "phase": int(tick.controller.get("phase", [-1] * (i + 1))[i]),
            "stance": int(tick.controller.get("stance", [-1] * (i + 1))[i]),
            "steps": int(tick.controller.get("steps", [0] * (i + 1))[i]),
            "imu": np.full(6, np.nan) if tick.imu is None else tick.imu[i].copy(),
            "tilt": np.array(
                [
                    tick.controller.get(k, np.full(i + 1, np.nan))[i]
                    for k in ("tilt_roll", "tilt_pitch")
                ]
            ),
        }
        # the rest of the controller's state: one number per simulation each
        # (docs/controllers.md), logged as controller/<name>
        for k, v in tick.controller.items():
            if k not in _STATE_LOGGED and np.ndim(v) == 1 and len(v) > i:
                row[f"state/{k}"] = float(v[i])
        for k, v in row.items():
            b.setdefault(k, []).append(v)
        if self.log is not None:
            # contacts are not bound fields: the log recomputes them from it
            self.states.append(self.batch.state[i].copy())
        n = len(b["time"])
        if self.log is not None and n - self.sent >= self.flush_ticks:
            self._send()
        if self.progress is not None:
            self.progress(tick.t)

    def _send(self) -> None:
        n = len(self.buf.get("time", ()))
        if n > self.sent:
            self.log.send(self.arrays(self.sent, n))
            self.log.contacts(
                self.buf["time"][self.sent : n], self.states[self.sent : n]
            )
            self.sent = n

    def finish(self) -> None:
        """After run(): the torso position after the last step, and the rest
        of the buffers to the log."""
        if self.batch is not None:
            self.final_torso_pos = self.xpos[self.sim, self.torso].copy()
        if self.log is not None:
            self._send()
            if self.final_torso_pos is not None:
                self.log.final(self.end_time(), self.final_torso_pos)

    def end_time(self) -> float:
        t = self.buf.get("time", [0.0])
        period = t[1] - t[0] if len(t) > 1 else 0.0
        return t[-1] + period

    def arrays(self, lo: int = 0, hi: int | None = None) -> dict[str, np.ndarray]:
        b = self.buf
        out = {k: np.asarray(v[lo:hi]) for k, v in b.items()}
        if not out:
            return out
        out["adc"] = out["adc_counts"] * self.lsb
        out["foot_z"] = out["xpos"][:, self.feet, 2]
        out["foot_x"] = out["xpos"][:, self.feet, 0]
        out["torso_pos"] = out["xpos"][:, self.torso]
        return out


# controller state the recording logs in its own panels (the rest goes to
# controller/<name>); `closing` is the gait's internal flag
_STATE_LOGGED = {"phase", "stance", "steps", "closing", "tilt_roll", "tilt_pitch"}
