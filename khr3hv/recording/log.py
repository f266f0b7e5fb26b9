"""Writing the Rerun recording. `RerunLog` sends a `ticks.Recorder`'s
batches of tick arrays with `rr.send_columns` (one chunk per entity and
batch), and the model's geometry (geometry.py) once as static data, to a
stream that `open_stream` opens with the viewer layout (layout.py). Entity
paths: entities.py. Rerun is imported inside the functions that write, so
that a run without a recording never imports it.
"""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np

from khr3hv import robot
from khr3hv.recording import entities as E
from khr3hv.recording.geometry import geoms_by_body, wxyz_to_xyzw
from khr3hv.recording.layout import blueprint
from khr3hv.sensor import OUTPUT_UNITS, OUTPUTS

SIDES = E.SIDES
ARROW_SCALE = 0.005  # [m/N] of the pad-force arrows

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
IMU_LEGENDS = {
    "gyro": [f"gyro {c} [rad/s]" for c in "xyz"],
    "accel": [f"accel {c} [m/s^2]" for c in "xyz"],
    "tilt": ["roll estimate [rad]", "pitch estimate [rad]"],
}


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
    """Sends ticks.Recorder batches to a rerun RecordingStream."""

    def __init__(self, rec, *, v_ref: float, scenario: dict | None = None):
        self.rec, self.v_ref, self.scenario = rec, v_ref, scenario
        self.last_phase: int | None = None

    def static(self, model: mujoco.MjModel) -> None:
        """The geometry of `model` (the recorded simulation's), once."""
        import rerun as rr

        self.forces = ContactForces(model)
        rec = self.rec
        rec.log(E.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.bodies = {}
        for b, items in geoms_by_body(model).items():
            path = E.GROUND if b == 0 else E.body(model.body(b).name)
            if b:
                self.bodies[b] = path
            for name, arch in items:
                rec.log(f"{path}/{name}", arch, static=True)
        for s in SIDES:
            c = SIDE_COLOURS[s]
            own = {"V_out": V_OUT_COLOUR, "adc": ADC_COLOUR}
            for q in E.FOOT_SERIES:
                name = "ADC" if q == "adc" else q
                rec.log(
                    E.foot(s, q),
                    rr.SeriesLines(
                        colors=[own.get(q, c)], names=f"{s} {name} [{UNITS[q]}]"
                    ),
                    static=True,
                )
            rec.log(
                E.leg_x(s),
                rr.SeriesLines(colors=[c], names=f"{s} foot x [m]"),
                static=True,
            )
        rec.log(
            E.V_REF,
            rr.SeriesLines(colors=[V_REF_COLOUR], names="V_REF [V]"),
            static=True,
        )
        for q in E.CONTROLLER_STATE:
            rec.log(E.controller(q), rr.SeriesLines(names=q), static=True)
        for q, names in IMU_LEGENDS.items():
            rec.log(E.imu(q), rr.SeriesLines(names=names), static=True)
        if self.scenario is not None:
            rec.log(
                E.SCENARIO,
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
            E.CONTACTS,
            indexes=[rr.TimeColumn(E.TIMELINE, duration=np.asarray(times))],
            columns=rr.Arrows3D.columns(
                origins=np.concatenate([p for p, _ in per_tick]),
                vectors=np.concatenate([v for _, v in per_tick]) * ARROW_SCALE,
            ).partition([len(p) for p, _ in per_tick]),
            recording=self.rec,
        )

    def send(self, a: dict[str, np.ndarray]) -> None:
        import rerun as rr

        rec, n = self.rec, len(a["time"])
        idx = [rr.TimeColumn(E.TIMELINE, duration=a["time"])]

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
                    quaternion=wxyz_to_xyzw(a["xquat"][:, b]),
                ),
                recording=rec,
            )
        vec = np.zeros((n, 2, 3))
        vec[:, :, 2] = a["f_press"] * ARROW_SCALE
        rr.send_columns(
            E.PAD_FORCE,
            indexes=idx,
            columns=rr.Arrows3D.columns(
                origins=a["pad_pos"].reshape(-1, 3),
                vectors=vec.reshape(-1, 3),
                colors=np.tile([[230, 30, 30]], (2 * n, 1)),
            ).partition([2] * n),
            recording=rec,
        )
        for j, s in enumerate(SIDES):
            for q in E.FOOT_SERIES:
                scalars(E.foot(s, q), a[q][:, j])
            scalars(E.leg_x(s), a["foot_x"][:, j])
        if math.isfinite(self.v_ref):
            scalars(E.V_REF, np.full(n, self.v_ref))
        scalars(E.TORSO_POS, a["torso_pos"])
        scalars(E.TORSO_ZAXIS, a["torso_zaxis"])
        for q in E.CONTROLLER_STATE:
            scalars(E.controller(q), a[q].astype(np.float64))
        for q in a:
            if q.startswith("state/") and len(a[q]) == n:
                scalars(E.controller(q[6:]), a[q].astype(np.float64))
        scalars(E.imu("gyro"), a["imu"][:, :3])
        scalars(E.imu("accel"), a["imu"][:, 3:])
        if np.isfinite(a["tilt"]).any():
            scalars(E.imu("tilt"), a["tilt"])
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
            E.EVENTS,
            indexes=[rr.TimeColumn(E.TIMELINE, duration=t)],
            columns=rr.TextLog.columns(text=texts),
            recording=self.rec,
        )
        del idx

    def final(self, t: float, torso_pos: np.ndarray) -> None:
        import rerun as rr

        rr.send_columns(
            E.FINAL_TORSO_POS,
            indexes=[rr.TimeColumn(E.TIMELINE, duration=[t])],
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
