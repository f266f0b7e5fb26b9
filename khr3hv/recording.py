"""Per-tick buffers of one episode and their Rerun recording.

`Recorder` is an `episode.run` on_tick hook: it copies one simulation's
values each control tick into lists (cheap), and hands them to a
`RerunLog` every `flush_ticks` ticks, which sends them with `rr.send_columns`
(one chunk per entity and batch). Geometry goes out once, as static data:
each body's visual geoms in its own frame, so that per tick only the body
transforms travel.

Entities (timeline `sim_time`, docs/cli.md):

    world/<body>                 Transform3D per tick; geoms below, static
    world/ground                 world-body geoms (rigid terrain), static
    world/pad_force              Arrows3D: pad normal force f_press per foot
    world/contacts               Arrows3D: each ground contact's force on the
                                 robot (normal and friction), per tick
    feet/<side>/{f_press,z,V_out,adc,foot_z}, feet/v_ref
    legs/x/<side>                foot x (the paper's Fig. 5)
    torso/pos, torso/zaxis       for the fall metric
    imu/gyro, imu/accel          the MCU's torso IMU samples [rad/s], [m/s^2]
    imu/tilt                     the balance layer's roll and pitch [rad]
    controller/{phase,stance,steps}, controller/events (TextLog)
    controller/<name>            every other number the controller's state()
                                 gives per simulation (the balance layer's
                                 corrections, a plugin's own state)
    episode/final_torso_pos      torso position after the last step
    scenario                     resolved scenario (JSON), static
"""

from __future__ import annotations

import json
import math
from typing import Any

import mujoco
import numpy as np

from khr3hv import robot
from khr3hv.sensor import OUTPUT_UNITS, OUTPUTS

SIDES = robot.SIDES
ARROW_SCALE = 0.005  # [m/N] of the pad-force arrows
_Z = OUTPUTS.index("z")
# Series the metrics and plots need, and what inspect reads back.
SERIES = (
    "f_press",
    "z",
    "V_out",
    "adc",
    "foot_z",
    "foot_x",
)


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
        self.zadr = [[a + _Z for a in side] for side in sensor_slices(model, self.pads)]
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
            "z": np.array([self.sdata[i, a].mean() for a in self.zadr]),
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


def _wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    return np.asarray(q)[..., [1, 2, 3, 0]]


def _rgba(model: mujoco.MjModel, g: int) -> list[int]:
    m = model.geom_matid[g]
    c = model.mat_rgba[m] if m >= 0 else model.geom_rgba[g]
    return [int(round(255 * float(x))) for x in c]


def _hfield_mesh(model: mujoco.MjModel, h: int):
    nrow, ncol = int(model.hfield_nrow[h]), int(model.hfield_ncol[h])
    rx, ry, top, _ = model.hfield_size[h]
    adr = model.hfield_adr[h]
    z = model.hfield_data[adr : adr + nrow * ncol].reshape(nrow, ncol) * top
    x, y = np.meshgrid(np.linspace(-rx, rx, ncol), np.linspace(-ry, ry, nrow))
    verts = np.stack([x, y, z], -1).reshape(-1, 3)
    r, c = np.meshgrid(np.arange(nrow - 1), np.arange(ncol - 1), indexing="ij")
    a = (r * ncol + c).ravel()
    tris = np.concatenate(
        [
            np.stack([a, a + 1, a + ncol + 1], 1),
            np.stack([a, a + ncol + 1, a + ncol], 1),
        ]
    )
    return verts, tris


def geoms_by_body(model: mujoco.MjModel) -> dict[int, list[tuple[str, Any]]]:
    """Rerun archetypes of each body's visual geoms (collision-only group 3
    left out), in the body's frame: body id -> [(name, archetype)]."""
    import rerun as rr

    out: dict[int, list] = {}
    solid = rr.components.FillMode.Solid
    for b in range(model.nbody):
        ids = [
            g
            for g in np.flatnonzero(model.geom_bodyid == b)
            if model.geom_group[g] != 3 and model.geom_rgba[g][3] > 0
        ]
        items: list[tuple[str, Any]] = []
        by_type: dict[int, list[int]] = {}
        for g in ids:
            by_type.setdefault(int(model.geom_type[g]), []).append(int(g))
        G = mujoco.mjtGeom
        for gt, gs in by_type.items():
            pos, size = model.geom_pos[gs], model.geom_size[gs]
            quat = _wxyz_to_xyzw(model.geom_quat[gs])
            col = [_rgba(model, g) for g in gs]
            # boxes and ellipsoids take MuJoCo's half sizes; a sphere's is its radius
            solids = {
                G.mjGEOM_BOX: ("boxes", rr.Boxes3D, size),
                G.mjGEOM_SPHERE: ("spheres", rr.Ellipsoids3D, size[:, :1].repeat(3, 1)),
                G.mjGEOM_ELLIPSOID: ("ellipsoids", rr.Ellipsoids3D, size),
            }
            if gt in solids:
                name, arch, half = solids[gt]
                items.append(
                    (
                        name,
                        arch(
                            centers=pos,
                            half_sizes=half,
                            quaternions=quat,
                            colors=col,
                            fill_mode=solid,
                        ),
                    )
                )
            elif gt == G.mjGEOM_CAPSULE:
                # rerun's capsule runs from its origin along +z: shift by half
                mats = np.empty((len(gs), 9))
                for j, g in enumerate(gs):
                    mujoco.mju_quat2Mat(mats[j], model.geom_quat[g])
                axis = mats.reshape(-1, 3, 3)[:, :, 2]
                start = pos - axis * size[:, 1:2]
                items.append(
                    (
                        "capsules",
                        rr.Capsules3D(
                            lengths=2 * size[:, 1],
                            radii=size[:, 0],
                            translations=start,
                            quaternions=quat,
                            colors=col,
                        ),
                    )
                )
            elif gt == G.mjGEOM_CYLINDER:
                items.append(
                    (
                        "cylinders",
                        rr.Cylinders3D(
                            lengths=2 * size[:, 1],
                            radii=size[:, 0],
                            centers=pos,
                            quaternions=quat,
                            colors=col,
                            fill_mode=solid,
                        ),
                    )
                )
            elif gt == G.mjGEOM_PLANE:
                for j in range(len(gs)):
                    sx, sy = (s if s > 0 else 5.0 for s in size[j, :2])
                    items.append(
                        (
                            f"plane{j}",
                            rr.Boxes3D(
                                centers=[pos[j]],
                                half_sizes=[[sx, sy, 1e-4]],
                                quaternions=[quat[j]],
                                colors=[col[j]],
                                fill_mode=solid,
                            ),
                        )
                    )
            elif gt == G.mjGEOM_HFIELD:
                for j, g in enumerate(gs):
                    v, tri = _hfield_mesh(model, int(model.geom_dataid[g]))
                    R = np.empty(9)
                    mujoco.mju_quat2Mat(R, model.geom_quat[g])
                    v = v @ R.reshape(3, 3).T + pos[j]
                    items.append(
                        (
                            f"hfield{j}",
                            rr.Mesh3D(
                                vertex_positions=v,
                                triangle_indices=tri,
                                albedo_factor=col[j],
                            ),
                        )
                    )
            # mesh geoms: none in this model
        if items:
            out[b] = items
    return out


# Line colours: per foot where a panel compares the feet, per quantity in
# the one-foot V_out/ADC panels (same side colour would make them one line).
SIDE_COLOURS = {"left": [40, 120, 220], "right": [220, 80, 40]}
V_OUT_COLOUR = [30, 150, 60]
ADC_COLOUR = [150, 50, 200]
V_REF_COLOUR = [90, 90, 90]
# Series names (legends) with their units: the sensor's outputs', the ADC
# reading in volts and the foot height
UNITS = {**dict(zip(OUTPUTS, OUTPUT_UNITS, strict=True)), "adc": "V", "foot_z": "m"}
# the IMU's series and their legends
IMU_SERIES = {
    "gyro": [f"gyro {c} [rad/s]" for c in "xyz"],
    "accel": [f"accel {c} [m/s^2]" for c in "xyz"],
    "tilt": ["roll estimate [rad]", "pitch estimate [rad]"],
}
# The robot stands about 0.36 m tall at the origin and walks along +x.
EYE_POSITION = [0.45, -0.85, 0.35]
EYE_TARGET = [0.1, 0.0, 0.17]


def blueprint():
    """Default viewer layout. View contents are explicit entity paths or a
    trailing `/**`: Rerun's query expressions have no inner wildcards."""
    import rerun.blueprint as rrb

    def ts(name, *paths):
        return rrb.TimeSeriesView(name=name, contents=list(paths))

    def per_side(q):
        return [f"feet/{s}/{q}" for s in SIDES]

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(
                    name="robot",
                    origin="/",
                    contents=["world/**"],
                    eye_controls=rrb.EyeControls3D(
                        kind=rrb.Eye3DKind.Orbital,
                        position=EYE_POSITION,
                        look_target=EYE_TARGET,
                        eye_up=[0, 0, 1],
                    ),
                ),
                rrb.TextLogView(name="controller events", origin="controller/events"),
                row_shares=[3, 1],
            ),
            rrb.Vertical(
                *(
                    ts(
                        f"{s} foot: V_out, ADC, V_REF [V]",
                        f"feet/{s}/V_out",
                        f"feet/{s}/adc",
                        "feet/v_ref",
                    )
                    for s in SIDES
                ),
                ts(
                    "torso IMU: gyro [rad/s], tilt estimate [rad]",
                    "imu/gyro",
                    "imu/tilt",
                ),
                ts("pad force f_press [N]", *per_side("f_press")),
                ts("sensor deflection z [m]", *per_side("z")),
                ts("leg x positions (Fig. 5) [m]", "legs/x/**"),
                ts(
                    "controller: phase, stance, steps [code, side, count]",
                    "controller/phase",
                    "controller/stance",
                    "controller/steps",
                ),
            ),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(expanded=True),
        rrb.SelectionPanel(expanded=True),
        rrb.TimePanel(expanded=True),
    )


class ContactForces:
    """The ground's contact forces on the robot, recomputed from a
    simulation's integration state (mjSTATE_INTEGRATION): contacts are not
    fields a batch binds.

    forces(state) -> (origins, forces [N]), each (ncontact, 3), world frame.
    """

    def __init__(self, model: mujoco.MjModel):
        self.model, self.data = model, mujoco.MjData(model)
        root = model.body_rootid[model.body(robot.TORSO_BODY).id]
        self.robot_geom = model.body_rootid[model.geom_bodyid] == root

    def __call__(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m, d = self.model, self.data
        mujoco.mj_setState(m, d, state, mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(m, d)
        pos, vec, f = [], [], np.zeros(6)
        for j in range(d.ncon):
            con = d.contact[j]
            r1, r2 = self.robot_geom[con.geom1], self.robot_geom[con.geom2]
            if con.efc_address < 0 or r1 == r2:
                continue
            mujoco.mj_contactForce(m, d, j, f)
            # f is in the contact frame, on geom2 from geom1
            world = con.frame.reshape(3, 3).T @ f[:3]
            pos.append(con.pos.copy())
            vec.append(world if r2 else -world)
        return np.reshape(pos, (-1, 3)), np.reshape(vec, (-1, 3))


class RerunLog:
    """Sends Recorder batches to a rerun RecordingStream."""

    def __init__(self, rec, *, v_ref: float, scenario: dict | None = None):
        self.rec, self.v_ref, self.scenario = rec, v_ref, scenario
        self.last_phase: int | None = None

    def static(self, model: mujoco.MjModel) -> None:
        """The geometry of `model` (the recorded simulation's), once."""
        import rerun as rr

        self.forces = ContactForces(model)
        rec = self.rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.bodies = {}
        for b, items in geoms_by_body(model).items():
            path = "world/ground" if b == 0 else f"world/{model.body(b).name}"
            if b:
                self.bodies[b] = path
            for name, arch in items:
                rec.log(f"{path}/{name}", arch, static=True)
        for s in SIDES:
            c = SIDE_COLOURS[s]
            own = {"V_out": V_OUT_COLOUR, "adc": ADC_COLOUR}
            for q in SERIES[:4] + ("foot_z",):
                name = "ADC" if q == "adc" else q
                rec.log(
                    f"feet/{s}/{q}",
                    rr.SeriesLines(
                        colors=[own.get(q, c)], names=f"{s} {name} [{UNITS[q]}]"
                    ),
                    static=True,
                )
            rec.log(
                f"legs/x/{s}",
                rr.SeriesLines(colors=[c], names=f"{s} foot x [m]"),
                static=True,
            )
        rec.log(
            "feet/v_ref",
            rr.SeriesLines(colors=[V_REF_COLOUR], names="V_REF [V]"),
            static=True,
        )
        for q in ("phase", "stance", "steps"):
            rec.log(f"controller/{q}", rr.SeriesLines(names=q), static=True)
        for q, names in IMU_SERIES.items():
            rec.log(f"imu/{q}", rr.SeriesLines(names=names), static=True)
        if self.scenario is not None:
            rec.log(
                "scenario",
                rr.TextDocument(json.dumps(self.scenario, indent=2)),
                static=True,
            )

    def contacts(self, times, states) -> None:
        """Each tick's contact force arrows, as one ragged column, from the
        simulation's integration state (mjSTATE_INTEGRATION) at each tick."""
        import rerun as rr

        if not len(times):
            return
        per_tick = [self.forces(s) for s in states]
        rr.send_columns(
            "world/contacts",
            indexes=[rr.TimeColumn("sim_time", duration=np.asarray(times))],
            columns=rr.Arrows3D.columns(
                origins=np.concatenate([p for p, _ in per_tick]),
                vectors=np.concatenate([v for _, v in per_tick]) * ARROW_SCALE,
            ).partition([len(p) for p, _ in per_tick]),
            recording=self.rec,
        )

    def send(self, a: dict[str, np.ndarray]) -> None:
        import rerun as rr

        rec, n = self.rec, len(a["time"])
        idx = [rr.TimeColumn("sim_time", duration=a["time"])]

        def scalars(path, values):
            rr.send_columns(
                path,
                indexes=idx,
                columns=rr.Scalars.columns(scalars=values),
                recording=rec,
            )

        for b, path in self.bodies.items():
            rr.send_columns(
                path,
                indexes=idx,
                columns=rr.Transform3D.columns(
                    translation=a["xpos"][:, b],
                    quaternion=_wxyz_to_xyzw(a["xquat"][:, b]),
                ),
                recording=rec,
            )
        vec = np.zeros((n, 2, 3))
        vec[:, :, 2] = a["f_press"] * ARROW_SCALE
        rr.send_columns(
            "world/pad_force",
            indexes=idx,
            columns=rr.Arrows3D.columns(
                origins=a["pad_pos"].reshape(-1, 3),
                vectors=vec.reshape(-1, 3),
                colors=np.tile([[230, 30, 30]], (2 * n, 1)),
            ).partition([2] * n),
            recording=rec,
        )
        for j, s in enumerate(SIDES):
            for q in SERIES[:5]:
                scalars(f"feet/{s}/{q}", a[q][:, j])
            scalars(f"legs/x/{s}", a["foot_x"][:, j])
        if math.isfinite(self.v_ref):
            scalars("feet/v_ref", np.full(n, self.v_ref))
        scalars("torso/pos", a["torso_pos"])
        scalars("torso/zaxis", a["torso_zaxis"])
        for q in ("phase", "stance", "steps"):
            scalars(f"controller/{q}", a[q].astype(np.float64))
        for q in a:
            if q.startswith("state/") and len(a[q]) == n:
                scalars(f"controller/{q[6:]}", a[q].astype(np.float64))
        scalars("imu/gyro", a["imu"][:, :3])
        scalars("imu/accel", a["imu"][:, 3:])
        if np.isfinite(a["tilt"]).any():
            scalars("imu/tilt", a["tilt"])
        self._events(a, idx)

    def _events(self, a, idx) -> None:
        import rerun as rr

        from khr3hv.controllers import PHASES

        phase = a["phase"]
        prev = np.concatenate(
            [[-2 if self.last_phase is None else self.last_phase], phase[:-1]]
        )
        ch = np.flatnonzero(phase != prev)
        self.last_phase = int(phase[-1])
        if not len(ch):
            return
        texts = []
        for k in ch:
            p = int(phase[k])
            name = PHASES[p] if 0 <= p < len(PHASES) else str(p)
            stance = SIDES[a["stance"][k]] if a["stance"][k] in (0, 1) else "-"
            texts.append(f"phase {name} (stance {stance}, steps {a['steps'][k]})")
        t = a["time"][ch]
        rr.send_columns(
            "controller/events",
            indexes=[rr.TimeColumn("sim_time", duration=t)],
            columns=rr.TextLog.columns(text=texts),
            recording=self.rec,
        )
        del idx

    def final(self, t: float, torso_pos: np.ndarray) -> None:
        import rerun as rr

        rr.send_columns(
            "episode/final_torso_pos",
            indexes=[rr.TimeColumn("sim_time", duration=[t])],
            columns=rr.Scalars.columns(scalars=np.asarray([torso_pos])),
            recording=self.rec,
        )


def open_stream(
    *,
    path=None,
    spawn: bool = False,
    connect: str | None = None,
):
    """A RecordingStream writing to `path` and/or a viewer (spawned, or the
    gRPC URL `connect`), with the blueprint."""
    import rerun as rr

    rec = rr.RecordingStream("khr3hv")
    sinks = []
    if path is not None:
        sinks.append(rr.FileSink(str(path)))
    if spawn:
        rr.spawn(connect=False)
        sinks.append(rr.GrpcSink())
    if connect:
        sinks.append(rr.GrpcSink(connect))
    rec.set_sinks(*sinks, default_blueprint=blueprint())
    return rec
