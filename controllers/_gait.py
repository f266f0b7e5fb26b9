"""The leg-motion primitive and the step sequencer shared by the gait
controllers.

The posture is seven numbers per simulation: the lateral weight-shift angle
(hip roll -r, ankle roll +r on both legs, as the lean_* keyframes; r > 0
moves the body over the left foot), the upper body's lean over the stance
hip (both hip rolls +l; the swing leg is lengthened by what the lean raises
its hip), each foot's x relative to its hip [m], each foot's lift [m] and
the crouch fraction. Every phase blends them from their start to their end
values with a cosine profile; sagittal leg IK (controllers._kinematics)
turns them into targets.
"""

from __future__ import annotations

import abc
import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from khr3hv.fields import Limit, field, limits, out_of_range

from ._balance import Balance, BalanceFields
from ._kinematics import (
    ANKLE_ROLL_MAX,
    CROUCH,
    HL,
    HR,
    LEAN,
    LEAN_MAX,
    NPARAM,
    ROLL,
    XL,
    XR,
    com_range,
    lean_for,
    targets,
)

# Phase codes (also logged as the controller's state).
SETTLE, SHIFT, WAIT, LIFT, SWING, DOWN, CENTER, DONE, PROBE, HOLD, UNLOAD = range(11)
PHASES = (
    "settle",
    "shift",
    "wait",
    "lift",
    "swing",
    "down",
    "center",
    "done",
    "probe",
    "hold",
    "unload",
)
WAITING = (WAIT, UNLOAD)  # the gait waits for its gate


def phase_table(*codes: int) -> np.ndarray:
    """(len(PHASES),) bool, true at these phase codes: `table[phase]` is the
    per-tick membership test (one index, where np.isin sorts)."""
    table = np.zeros(len(PHASES), dtype=bool)
    table[list(codes)] = True
    return table


IS_WAITING = phase_table(*WAITING)
_IN_AIR = phase_table(SWING, DOWN, PROBE)
_LINEAR = phase_table(PROBE, UNLOAD)  # blended at constant speed
LEFT, RIGHT = 0, 1

MAX_RETRIES = 2  # a foot lost over a dip steps again, half as far, this often
# a swing foot touching within this fraction of the swing, the body upright
# (both tilt estimates under SCUFF_TILT), is lifted again one lift_height
# higher, at most MAX_SCUFFS times a step (balance layer only; measured
# variants in docs/gait.md)
SCUFF_FRACTION = 0.3
MAX_SCUFFS = 1
SCUFF_TILT = 0.02  # [rad]


def _m(hi: float, help: str) -> Limit:
    """A length in [0, hi] m."""
    return Limit(float, 0.0, hi, unit="m", help=help)


def _s(help: str, positive: bool = False) -> Limit:
    """A duration >= 0 s (positive: > 0 s)."""
    return Limit(float, 0.0, None, lo_open=positive, unit="s", help=help)


@dataclass(kw_only=True, frozen=True)
class GaitConfig(BalanceFields):
    """Parameters of the leg-motion primitive and the step sequence (SI),
    and the balance layer's (controllers._balance.BalanceFields).

    A quasi-static walk (docs/gait.md): shift the centre of mass over the
    stance foot, lift, swing, put down. None depends on the ground.
    com_target sets the upper body's lean: the least lean that puts the
    centre of mass (computed from the robot's model and the commanded joint
    angles) at least this far outboard of the stance foot's ankle roll axis
    while the other foot is up (the sole reaches 10 mm inboard and 62 mm
    outboard of it); none where the weight shift alone puts it there.
    """

    n_steps: int = field(
        40, Limit(int, 0, None, help="foot-steps before the closing step")
    )
    step_length: float = field(
        0.04, _m(0.06, "swing foot lands this far ahead of the stance foot")
    )
    # lift_height + unload + wait_unload: at most 0.06 m
    lift_height: float = field(0.02, _m(0.06, "foot lift above the unloaded height"))
    shift_roll: float = field(
        ANKLE_ROLL_MAX,
        Limit(
            float,
            0.0,
            ANKLE_ROLL_MAX,
            lo_open=True,
            unit="rad",
            help="weight-shift angle in double support (ankle roll range)",
        ),
    )
    com_target: float = field(
        0.012,
        Limit(float, unit="m", help="CoM outboard of the stance ankle roll axis"),
    )
    unload: float = field(0.004, _m(0.06, "swing leg shortening during the shift"))
    # while the gate is shut the swing leg shortens on, at most this much
    # more over wait_unload_time, and then holds: the weight moves on until
    # the stance foot reads V_REF even where the ground holds the other foot up
    wait_unload: float = field(0.01, _m(0.06, "more shortening while the gate is shut"))
    wait_unload_time: float = field(
        0.5, _s("over which wait_unload goes on", positive=True)
    )
    settle_time: float = field(0.3, _s("from the stable pose to the walking bend"))
    shift_time: float = field(
        0.6, _s("weight shift (and body forward) in double support", positive=True)
    )
    lift_time: float = field(0.12, _s("lift", positive=True))
    swing_time: float = field(0.2, _s("swing", positive=True))
    down_time: float = field(0.15, _s("down", positive=True))
    center_time: float = field(0.6, _s("back to the stable position at the end"))
    bend: float = field(
        0.4, Limit(float, 0.1, 0.8, unit="rad", help="knee half-bend while walking")
    )
    crouch: float = field(
        0.0, _m(0.03, "hip lowered during settle, kept while walking")
    )
    # at most unload + lift_height
    land_height: float = field(
        0.003, _m(0.06, "down target above the stance foot's level")
    )

    def __post_init__(self) -> None:
        super().__post_init__()  # every declared field, the balance layer's too
        declared = limits(self)
        for f in dataclasses.fields(self):
            # a plugin's field without a Limit: a finite number >= 0, as before
            v = getattr(self, f.name)
            if f.name not in declared and not (
                isinstance(v, int | float) and math.isfinite(v) and v >= 0
            ):
                raise out_of_range(f.name, v, "a finite number >= 0")
        top = self.unload + self.lift_height
        if self.land_height > top:
            raise out_of_range(
                "land_height", self.land_height, f"<= unload + lift_height = {top:g} m"
            )
        if self.lift_height + self.unload + self.wait_unload > 0.06:
            raise out_of_range(
                "lift_height",
                self.lift_height,
                "such that lift_height + unload + wait_unload <= 0.06 m",
            )
        hi = com_range(self.shift_roll, self.bend, self.lift_height)[1]
        if self.com_target > hi:
            raise out_of_range(
                "com_target",
                self.com_target,
                f"<= {hi:.4f} m (the most a lean of {LEAN_MAX} rad gives at this "
                "shift_roll, bend and lift_height)",
            )

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)

    @property
    def lean(self) -> float:
        """[rad] the upper-body lean that meets com_target (from the model)."""
        return lean_for(self.com_target, self.shift_roll, self.bend, self.lift_height)


class Sequencer(abc.ABC):
    """Table II's loop as a batch state machine: settle; N times {shift onto
    the stance foot, wait for the gate, lift, swing, put down}, alternating
    legs, the right leg first; a closing step that brings the rear foot beside
    the front one; back to the stable position.

    Subclasses define gate(v, t) -> (nsim,) bool: may the swing leg lift now.
    It is called every tick; its value is read for the sims in WAIT and, from
    `gate_from` (a config field, default 1) of the shift on, in SHIFT.

    A subclass whose `sensed` is true also defines touched(v_swing, base) ->
    (nsim,) bool: has the swing foot landed, from its sample against its
    unloaded level (the mean over SWING). Its foot goes down until touched:
    an early touch ends DOWN, an untouched foot keeps lowering after DOWN
    (PROBE, `probe_speed` down to `probe_depth` below the stance foot), and
    each landed leg keeps its length (both legs re-centred) instead of being
    stretched back to the nominal height. A foot that reaches the probe's
    depth untouched is never loaded: the robot holds its stance (HOLD).
    Otherwise DOWN ends on its clock at land_height. With the balance layer
    a sensed gait re-steps a lost foot (up to MAX_RETRIES) and, where the
    gate is still shut after WAIT's unloading, shortens the swing leg on at
    unload_speed to the lift's top (UNLOAD), the gate still deciding the lift;
    a swing foot scuffed early in its swing, the body upright, is lifted
    again (SCUFF_FRACTION, SCUFF_TILT, MAX_SCUFFS), and while it waits a
    body rolled over push_roll towards the swing foot is pushed back by
    that leg (push_length at unload_speed, on the targets only).
    """

    sensed = False
    gate_from = 1.0  # fraction of the shift from which the gate is read

    def __init__(self, *, nsim: int, config: GaitConfig):
        if nsim < 1:
            raise ValueError(
                f"nsim = {nsim!r} is out of range: must be an integer >= 1"
            )
        if self.sensed and self.touched is None:
            raise TypeError(f"{type(self).__name__} is sensed but defines no touched()")
        self.nsim = nsim
        self.config = config
        self.lean = config.lean
        self.balance = Balance(nsim, config) if config.balance == "imu" else None
        self.reset()

    # -- state ---------------------------------------------------------------

    def reset(self) -> np.ndarray:
        n = self.nsim
        self.phase = np.full(n, SETTLE, dtype=np.int64)
        self.t0 = np.zeros(n)  # phase start [s]; first call sets it
        self._started = False
        self.p0 = np.zeros((n, NPARAM))
        self.p1 = np.zeros((n, NPARAM))
        # each column blends on its own clock: a phase restarts only the
        # columns it retargets, so an early lift leaves the shift running
        self.c0 = np.zeros((n, NPARAM))  # column blend start [s]
        self.cdur = np.zeros((n, NPARAM))  # column blend duration [s]
        self.clin = np.zeros((n, NPARAM), dtype=bool)  # linear (probe) blend
        self.stance = np.full(n, LEFT, dtype=np.int64)  # V_L gates the right leg
        self.steps = np.zeros(n, dtype=np.int64)  # commanded steps put down
        self.closing = np.zeros(n, dtype=bool)
        self.retries = np.zeros(n, dtype=np.int64)  # re-steps of a lost foot
        self.scuffs = np.zeros(n, dtype=np.int64)  # re-lifts of a scuffed swing
        self.base_sum = np.zeros(n)  # swing foot's samples during SWING
        self.base_n = np.zeros(n)
        self.push = np.zeros(n)  # [m] swing leg lengthened while waiting
        if self.config.n_steps > 0:
            self.p1[:, CROUCH] = 1.0  # settle lowers the hip
        self.params = np.zeros((n, NPARAM))
        self.ctrl = self._targets(self.params)
        if self.balance is not None:
            self.balance.reset()
        return self.ctrl.copy()

    def _targets(self, params: np.ndarray) -> np.ndarray:
        return targets(params, self.config.bend, self.config.crouch)

    def state(self) -> dict[str, np.ndarray]:
        out = {
            "phase": self.phase.copy(),
            "stance": self.stance.copy(),
            "steps": self.steps.copy(),
            "closing": self.closing.copy(),
        }
        if self.balance is not None:
            out.update(self.balance.state())
            if self.sensed:
                out["push"] = self.push.copy()
        return out

    @abc.abstractmethod
    def gate(self, v_adc: np.ndarray, t: float) -> np.ndarray:
        """(nsim,) bool: may the swing leg lift now."""

    # touched(v_swing, base) -> (nsim,) bool: has the swing foot landed. A
    # sensed subclass defines it (checked at construction); a clocked one has
    # none, and the step never asks.
    touched = None

    # -- stepping ------------------------------------------------------------

    def _probe_time(self) -> float:
        c = self.config
        return (c.land_height + c.probe_depth) / c.probe_speed

    def _duration(self) -> np.ndarray:
        """(nsim,) [s] each simulation's phase duration."""
        return self._durations[self.phase]

    @functools.cached_property
    def _durations(self) -> np.ndarray:
        c = self.config
        return np.array(
            [
                c.settle_time,
                c.shift_time,
                c.wait_unload_time,
                c.lift_time,
                c.swing_time,
                c.down_time,
                c.center_time,
                np.inf,
                self._probe_time() if self.sensed else np.inf,
                np.inf,
                c.lift_height / c.unload_speed,
            ]
        )

    def step(
        self, v_adc: np.ndarray, t: float, imu: np.ndarray | None = None
    ) -> np.ndarray:
        """Targets (nsim, nu) from the ADC samples (nsim, 2) [V] (left,
        right) at time t [s], and with balance = "imu" the IMU samples
        (nsim, 6): gyro [rad/s], accelerometer [m/s^2] (khr3hv.imu)."""
        v = np.asarray(v_adc, dtype=float)
        if v.shape != (self.nsim, 2):
            raise ValueError(f"v_adc has shape {v.shape}; expected ({self.nsim}, 2)")
        if self.balance is not None and imu is None:
            raise ValueError('balance = "imu" needs the IMU samples: step(v, t, imu)')
        if self.sensed and self.balance is not None:
            self._push(t)
        if not self._started:
            self.t0[:] = t
            self.c0[:] = t
            self.cdur[:] = self._duration()[:, None]
            self._started = True
        dur = self._duration()
        elapsed = t - self.t0
        done = elapsed >= dur - 1e-9
        wait = IS_WAITING[self.phase]
        # with the balance layer a sensed gait whose gate is still shut when
        # the wait's unloading has run its course unloads on (UNLOAD)
        unload = done & (self.phase == WAIT) & self.sensed & (self.balance is not None)
        # the gate is read in WAIT and, from `gate_from` of the shift on,
        # already in SHIFT: an open gate ends the shift's phase early and its
        # blend finishes during the lift
        early = (self.phase == SHIFT) & (elapsed >= self.gate_from * dur - 1e-9)
        gate = self.gate(v, t)  # every tick: a gate may count samples
        done[wait] = gate[wait]
        done[early] |= gate[early]
        touch = np.zeros(self.nsim, dtype=bool)
        if self.sensed:
            v_sw = np.where(self.stance == LEFT, v[:, 1], v[:, 0])
            base = self.base_sum / np.maximum(self.base_n, 1)
            air = _IN_AIR[self.phase]
            touch = air & (self.base_n >= 3) & self.touched(v_sw, base)
            sw = (self.phase == SWING) & ~touch
            self.base_sum[sw] += v_sw[sw]
            self.base_n[sw] += 1
        self._advance(done, t, touch, unload & ~gate)
        dur = self.cdur
        # a column with no blend time (0 or inf) is at its end
        tau = np.divide(
            t - self.c0, dur, out=np.ones_like(dur), where=np.isfinite(dur) & (dur > 0)
        )
        tau = np.minimum(np.maximum(tau, 0.0), 1.0)
        # cosine blends; the probe lowers at constant speed
        s = np.where(self.clin, tau, 0.5 - 0.5 * np.cos(np.pi * tau))
        self.params = self.p0 + (self.p1 - self.p0) * s
        params = self.params
        if self.balance is not None and self.push.any():  # pushing legs, longer
            params = params.copy()
            rows = np.arange(self.nsim)
            params[rows, np.where(self.stance == LEFT, HR, HL)] -= self.push
        self.ctrl = self._targets(params)
        if self.balance is not None:
            self.ctrl = self.balance.correct(
                self.ctrl, imu, t, self.params[:, LEAN], IS_WAITING[self.phase]
            )
        return self.ctrl.copy()

    def _push(self, t: float) -> None:
        """The swing leg's push while the gait waits (push_roll): from the
        last tick's phase, posture and tilt, so it is still on for the tick
        on which the lift begins, and zero from the next."""
        f = self.balance.filter  # not updated yet this tick: its last is the gait's
        dt = 0.0 if f.t_prev is None else t - f.t_prev
        c = self.config
        waiting = IS_WAITING[self.phase]
        roll = f.tilt[:, 0] + self.params[:, LEAN]
        towards = np.where(self.stance == LEFT, roll, -roll)  # the swing foot's side
        grow = waiting & (towards > c.push_roll)
        longer = np.minimum(self.push + grow * (c.unload_speed * dt), c.push_length)
        self.push = np.where(waiting, longer, 0.0)

    def _advance(
        self, done: np.ndarray, t: float, touch: np.ndarray, unload: np.ndarray
    ) -> None:
        if not (done.any() or touch.any() or unload.any()):
            return  # no phase ends this tick (the usual case)
        c = self.config
        old = self.phase.copy()
        new = old.copy()
        p1 = self.p1.copy()
        rows = np.arange(self.nsim)
        sw_x = np.where(self.stance == LEFT, XR, XL)  # swing foot's columns
        st_x = np.where(self.stance == LEFT, XL, XR)
        sw_h = sw_x + 2
        st_h = st_x + 2

        # DOWN -> next step, closing step or centre: sensed, when the foot
        # reports contact in DOWN or PROBE; else on DOWN's clock. A probe
        # that reaches its depth untouched never shifts the weight onto that
        # foot: the robot holds its stance (HOLD, posture kept) rather than
        # step blind.
        if self.sensed:
            # with the balance layer a foot that touches in the first part of
            # its swing (scuffed on a bump it has not cleared) is lifted
            # again, higher, instead of landing where it started: such steps
            # went nowhere, and their episodes crept (docs/gait.md)
            scuff = (
                touch
                & (old == SWING)
                & (t - self.t0 < SCUFF_FRACTION * c.swing_time - 1e-9)
                & (self.scuffs < MAX_SCUFFS)
                & (self.balance is not None)
            )
            if scuff.any():
                # not a body tipping onto the foot: that foot must land
                scuff &= self.balance.upright(SCUFF_TILT)
            self.scuffs[scuff] += 1
            new[scuff] = LIFT
            r = rows[scuff]
            p1[r, sw_h[r]] = self.params[r, sw_h[r]] + c.lift_height
            m = touch & ~scuff
            probe = done & (old == DOWN) & ~m
            new[probe] = PROBE
            r = rows[probe]
            p1[r, sw_h[r]] = self.params[r, st_h[r]] - c.probe_depth
            lost = done & (old == PROBE) & ~touch
            # with the balance layer a lost foot steps again, half as far
            # (lift, swing back, down, sensed), up to MAX_RETRIES times
            retry = lost & (self.retries < MAX_RETRIES) & (self.balance is not None)
            self.retries[retry] += 1
            new[retry] = LIFT
            r = rows[retry]
            p1[r, sw_h[r]] = self.params[r, sw_h[r]] + c.lift_height + c.probe_depth
            hold = lost & ~retry
            new[hold] = HOLD
            p1[hold] = self.params[hold]
        else:
            m = done & (old == DOWN)
        # a foot that touches while still swinging (a bump, or the body
        # tipping onto it) lands where it is
        if self.sensed and self.balance is not None and m.any():
            r = rows[m]
            self.balance.touchdown(r, self.params[r, sw_h[r]] - self.params[r, st_h[r]])
        caught = m & (old == SWING)
        r = rows[caught]
        p1[r, sw_x[r]] = self.params[r, sw_x[r]]
        self.retries[m] = 0
        self.scuffs[m] = 0
        self.steps[m & ~self.closing] += 1
        fin = m & self.closing
        new[fin] = CENTER
        p1[fin] = 0.0
        nxt = m & ~self.closing
        self.closing[nxt & (self.steps >= c.n_steps)] = True
        self.stance[nxt] = 1 - self.stance[nxt]  # the landed foot carries next
        # recompute columns for sims whose stance changed
        sw_x = np.where(self.stance == LEFT, XR, XL)
        st_x = np.where(self.stance == LEFT, XL, XR)
        sw_h, st_h = sw_x + 2, st_x + 2
        shift = nxt | (done & (old == SETTLE))
        p1[shift, CROUCH] = 1.0
        if c.n_steps == 0:
            # no steps: straight to the stable position
            new[done & (old == SETTLE)] = DONE
            shift = nxt
        new[shift] = SHIFT
        r = rows[shift]
        left = self.stance[r] == LEFT
        p1[r, ROLL] = np.where(left, c.shift_roll, -c.shift_roll)
        p1[r, LEAN] = 0.0  # upright in double support
        xs = p1[r, st_x[r]]  # where the new stance foot was put (or caught)
        p1[r, st_x[r]] = 0.0  # body forward over the stance foot
        p1[r, sw_x[r]] = p1[r, sw_x[r]] - xs  # swing foot stays planted
        # both legs back to their nominal length (the swing leg unloaded):
        # a leg that kept the length at which its foot touched left the
        # other foot loaded on bumps, and the gate shut (docs/gait.md)
        p1[r, sw_h[r]] = c.unload
        p1[r, st_h[r]] = 0.0

        m = done & (old == SHIFT)
        new[m] = WAIT
        r = rows[m]
        p1[r, sw_h[r]] = self.p1[r, sw_h[r]] + c.wait_unload
        # a swing foot still loaded after the wait's unloading (propped on a
        # bump, the body upright): the swing leg shortens on at unload_speed
        # up to the lift's usual top, and the gate still decides the lift
        top = c.unload + c.wait_unload + c.lift_height
        new[unload] = UNLOAD
        r = rows[unload]
        p1[r, sw_h[r]] = top
        m = done & IS_WAITING[old]
        new[m] = LIFT
        r = rows[m]
        up = self.params[r, sw_h[r]] + c.lift_height
        # from UNLOAD the lift goes no higher than from a short wait
        p1[r, sw_h[r]] = np.where(
            old[r] == UNLOAD, np.maximum(self.params[r, sw_h[r]], top), up
        )
        # single support: lean the upper body over the stance foot
        p1[r, LEAN] = np.where(self.stance[r] == LEFT, self.lean, -self.lean)
        m = done & (old == LIFT)
        new[m] = SWING
        r = rows[m]
        step = c.step_length
        if self.sensed and self.balance is not None:
            step = self.balance.step_length()[r]  # adapted to the ground
        step = step * 0.5 ** self.retries[r]
        p1[r, sw_x[r]] = np.where(self.closing[r], 0.0, step)
        self.base_sum[m] = 0.0
        self.base_n[m] = 0
        m = done & (old == SWING)
        new[m] = DOWN
        r = rows[m]
        # aim at the stance foot's level, land_height short, upright again:
        # the lean lowers the swing hip back as the foot goes down
        p1[r, sw_h[r]] = self.params[r, st_h[r]] + c.land_height
        p1[r, LEAN] = 0.0
        m = done & (old == CENTER)
        new[m] = DONE

        changed = new != old
        self.t0[changed] = t
        self.phase = new
        # restart only the retargeted columns of the sims that changed phase
        col = changed[:, None] & (p1 != self.p1)
        self.p0[col] = self.params[col]
        self.p1[col] = p1[col]
        self.c0[col] = t
        dur = self._duration()[:, None]
        # the lean blends over the lift and the swing
        dur = np.where(
            (new == LIFT)[:, None] & (np.arange(NPARAM) == LEAN),
            c.lift_time + c.swing_time,
            dur,
        )
        self.cdur = np.where(col, dur, self.cdur)
        self.clin = np.where(col, _LINEAR[new][:, None], self.clin)
