"""The leg-motion primitive and the step sequencer shared by `table2` and
`open-loop`.

The posture is five numbers per simulation: the lateral weight-shift angle
(hip roll -r, ankle roll +r on both legs, as the lean_* keyframes; r > 0
moves the body over the left foot), each foot's x relative to its hip [m]
and each foot's lift [m]. Every phase blends them from their start to their
end values with a cosine profile; sagittal leg IK turns them into targets.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from khr3hv import robot

# Phase codes (also logged as the controller's state).
SETTLE, SHIFT, WAIT, LIFT, SWING, DOWN, CENTER, DONE, PROBE = range(9)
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
)
ROLL, XL, XR, HL, HR, CROUCH = range(6)
NPARAM = 6
LEFT, RIGHT = 0, 1

THIGH = 0.065  # [m] hip pitch to knee (model README)
SHANK = 0.065  # [m] knee to ankle pitch
_JOINT = {n: i for i, n in enumerate(robot.ACTUATOR_NAMES)}
_ANKLE_ROLL_MAX = 0.166  # [rad] left ankle roll upper limit (mirrored right)


@dataclass(kw_only=True, frozen=True)
class GaitConfig:
    """Parameters of the leg-motion primitive and the step sequence (SI).

    Defaults are quasi-static (docs/references.md, gait references: shift
    the centre of mass, lift, swing, put down); reasons in docs/gait.md.
    None depends on the ground.
    """

    n_steps: int = 8  # N foot-steps before the closing step
    step_length: float = 0.021  # [m] swing foot lands this far ahead of the stance foot
    lift_height: float = 0.02  # [m] foot lift above the unloaded height
    shift_roll: float = (
        0.14  # [rad] weight-shift angle: CoM 4 mm inside the sole centre
    )
    unload: float = 0.004  # [m] swing leg shortening during the shift
    settle_time: float = 0.2  # [s] stable stance before the first step
    shift_time: float = 1.0  # [s] weight shift (and body forward) in double support
    lift_time: float = 0.12  # [s]
    swing_time: float = 0.2  # [s]
    down_time: float = 0.2  # [s]
    center_time: float = 0.6  # [s] back to the stable position at the end
    bend: float = robot.STABLE_BEND  # [rad] knee half-bend of the stable pose
    crouch: float = 0.0  # [m] hip lowered during settle, kept while walking
    land_height: float = 0.003  # [m] down target; the next shift loads the foot

    def __post_init__(self) -> None:
        if not (isinstance(self.n_steps, int) and self.n_steps >= 0):
            raise ValueError(f"n_steps = {self.n_steps!r}: must be an integer >= 0")
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "n_steps":
                continue
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{f.name} = {v!r}: must be a finite number >= 0")
        for f in ("lift_time", "swing_time", "down_time", "shift_time"):
            if getattr(self, f) <= 0:
                raise ValueError(f"{f} = {getattr(self, f)!r}: must be > 0")
        if not 0 < self.shift_roll <= _ANKLE_ROLL_MAX:
            raise ValueError(
                f"shift_roll = {self.shift_roll!r}: must be in (0, {_ANKLE_ROLL_MAX}]"
                " rad (ankle roll range)"
            )
        if self.crouch > 0.03:
            raise ValueError(f"crouch = {self.crouch!r}: must be in [0, 0.03] m")
        if self.land_height > self.unload + self.lift_height:
            raise ValueError("land_height must be <= unload + lift_height")
        if self.lift_height + self.unload > 0.06:
            raise ValueError("lift_height + unload must be <= 0.06 m")

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)


def leg_ik(x: np.ndarray, h: np.ndarray, bend: float):
    """Hip pitch, knee, ankle pitch [rad] that put a flat foot x [m] ahead of
    and h [m] above its stable-pose position relative to the hip."""
    z0 = (THIGH + SHANK) * math.cos(bend)
    z = z0 - h  # hip-to-ankle drop, > 0
    d = np.minimum(np.hypot(x, z), 0.995 * (THIGH + SHANK))
    knee = 2 * np.arccos(d / (THIGH + SHANK))  # equal thigh and shank
    hip = np.arctan2(-x, z) - knee / 2
    return hip, knee, -(hip + knee)


def targets(params: np.ndarray, bend: float, crouch: float = 0.0) -> np.ndarray:
    """Servo targets (nsim, nu) in actuator order from posture params; the
    CROUCH column (0..1) lowers the hip by that fraction of `crouch` [m]."""
    out = np.zeros((params.shape[0], len(robot.ACTUATOR_NAMES)))
    roll = params[:, ROLL]
    for side, xi, hi in (("left", XL, HL), ("right", XR, HR)):
        h = params[:, hi] + crouch * params[:, CROUCH]  # feet up = hip down
        hip, knee, ankle = leg_ik(params[:, xi], h, bend)
        out[:, _JOINT[f"{side}_hip_pitch"]] = hip
        out[:, _JOINT[f"{side}_knee"]] = knee
        out[:, _JOINT[f"{side}_ankle_pitch"]] = ankle
        out[:, _JOINT[f"{side}_hip_roll"]] = -roll
        out[:, _JOINT[f"{side}_ankle_roll"]] = roll
    return out


class Sequencer(abc.ABC):
    """Table II's loop as a batch state machine: settle; N times {shift onto
    the stance foot, wait for the gate, lift, swing, put down}, alternating
    legs, the right leg first; a closing step that brings the rear foot beside
    the front one; back to the stable position.

    Subclasses define gate(v_adc, t) -> (nsim,) bool: may the swing leg lift
    now. It is called every tick; its value is read for the sims in WAIT
    and, from `gate_from` (a config field, default 1) of the shift on, in
    SHIFT. A subclass that sets `guided`
    defines touched(v_swing, base) -> (nsim,) bool: the swing foot's sample
    against its unloaded level (the mean over SWING); after DOWN it keeps
    lowering the foot (PROBE, `probe_speed` down to `probe_depth` below the
    stance foot) until touched, and each landed leg keeps its length (both
    legs re-centred) instead of being stretched back to the nominal height;
    a foot that reaches the probe's depth untouched is never loaded: the
    robot holds that stance (DONE).
    """

    guided = False

    def __init__(self, *, nsim: int, config: GaitConfig):
        if nsim < 1:
            raise ValueError(f"nsim = {nsim!r}: must be >= 1")
        self.nsim = nsim
        self.config = config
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
        self.base_sum = np.zeros(n)  # swing foot's samples during SWING
        self.base_n = np.zeros(n)
        if self.config.n_steps > 0:
            self.p1[:, CROUCH] = 1.0  # settle lowers the hip
        self.params = np.zeros((n, NPARAM))
        self.ctrl = targets(self.params, self.config.bend, self.config.crouch)
        return self.ctrl.copy()

    def state(self) -> dict[str, np.ndarray]:
        return {
            "phase": self.phase.copy(),
            "stance": self.stance.copy(),
            "steps": self.steps.copy(),
            "closing": self.closing.copy(),
        }

    @abc.abstractmethod
    def gate(self, v_adc: np.ndarray, t: float) -> np.ndarray:
        """(nsim,) bool: may the swing leg lift now."""

    def touched(self, v_swing: np.ndarray, base: np.ndarray) -> np.ndarray:
        """(nsim,) bool: has the swing foot landed (read when `guided`)."""
        return np.zeros(len(v_swing), dtype=bool)

    # -- stepping ------------------------------------------------------------

    def _duration(self) -> np.ndarray:
        c = self.config
        table = np.array(
            [
                c.settle_time,
                c.shift_time,
                getattr(c, "wait_unload_time", 0.0) if self.guided else 0.0,
                c.lift_time,
                c.swing_time,
                c.down_time,
                c.center_time,
                np.inf,
                (c.land_height + getattr(c, "probe_depth", 0.0))
                / getattr(c, "probe_speed", 1.0),
            ]
        )
        return table[self.phase]

    def step(self, v_adc: np.ndarray, t: float) -> np.ndarray:
        """Targets (nsim, nu) from the ADC samples (nsim, 2) [V] at time t."""
        v_adc = np.asarray(v_adc, dtype=float)
        if v_adc.shape != (self.nsim, 2):
            raise ValueError(
                f"v_adc has shape {v_adc.shape}; expected ({self.nsim}, 2)"
            )
        if not self._started:
            self.t0[:] = t
            self.c0[:] = t
            self.cdur[:] = self._duration()[:, None]
            self._started = True
        dur = self._duration()
        elapsed = t - self.t0
        done = elapsed >= dur - 1e-9
        wait = self.phase == WAIT
        # the gate is read in WAIT and, from `gate_from` of the shift on,
        # already in SHIFT: an open gate ends the shift's phase early and its
        # blend finishes during the lift
        early = (self.phase == SHIFT) & (
            elapsed >= getattr(self.config, "gate_from", 1.0) * dur - 1e-9
        )
        gate = self.gate(v_adc, t)  # every tick: a gate may count samples
        done[wait] = gate[wait]
        done[early] |= gate[early]
        touch = np.zeros(self.nsim, dtype=bool)
        if self.guided:
            v_sw = np.where(self.stance == LEFT, v_adc[:, 1], v_adc[:, 0])
            sw = self.phase == SWING
            self.base_sum[sw] += v_sw[sw]
            self.base_n[sw] += 1
            down = (self.phase == DOWN) | (self.phase == PROBE)
            base = self.base_sum / np.maximum(self.base_n, 1)
            touch = down & (self.base_n > 0) & self.touched(v_sw, base)
        self._advance(done, t, touch)
        dur = self.cdur
        with np.errstate(invalid="ignore", divide="ignore"):
            tau = np.clip((t - self.c0) / dur, 0.0, 1.0)
        tau = np.where(np.isfinite(dur) & (dur > 0), tau, 1.0)
        # cosine blends; the probe lowers at constant speed
        s = np.where(self.clin, tau, 0.5 - 0.5 * np.cos(np.pi * tau))
        self.params = self.p0 + (self.p1 - self.p0) * s
        self.ctrl = targets(self.params, self.config.bend, self.config.crouch)
        return self.ctrl.copy()

    def _advance(self, done: np.ndarray, t: float, touch: np.ndarray) -> None:
        c = self.config
        old = self.phase.copy()
        new = old.copy()
        p1 = self.p1.copy()
        rows = np.arange(self.nsim)
        sw_x = np.where(self.stance == LEFT, XR, XL)  # swing foot's columns
        st_x = np.where(self.stance == LEFT, XL, XR)
        sw_h = sw_x + 2
        st_h = st_x + 2

        # DOWN (guided: touched in DOWN or PROBE) -> next step, closing step
        # or centre. A probe that reaches its depth untouched never shifts the
        # weight onto that foot: the robot holds its stance (DONE, posture
        # kept) rather than step blind.
        if self.guided:
            m = touch
            probe = done & (old == DOWN) & ~m
            new[probe] = PROBE
            r = rows[probe]
            p1[r, sw_h[r]] = self.params[r, st_h[r]] - c.probe_depth
            lost = done & (old == PROBE) & ~touch
            new[lost] = DONE
            p1[lost] = self.params[lost]
        else:
            m = done & (old == DOWN)
        # a touched foot is pressed `press` further by the next shift: it
        # loads the new stance leg against the servos' and ground's compliance
        landed_h = self.params[rows, sw_h] - np.where(
            touch, getattr(c, "press", 0.0), 0.0
        )
        other_h = self.params[rows, st_h].copy()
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
        p1[r, ROLL] = np.where(self.stance[r] == LEFT, c.shift_roll, -c.shift_roll)
        xs = self.p1[r, st_x[r]]
        p1[r, st_x[r]] = 0.0  # body forward over the stance foot
        p1[r, sw_x[r]] = self.p1[r, sw_x[r]] - xs  # swing foot stays planted
        if self.guided:
            # keep the leg lengths where the feet found the ground: the new
            # stance leg is the one that just landed (its old swing columns)
            ctr = 0.5 * (landed_h[r] + other_h[r])
            p1[r, st_h[r]] = landed_h[r] - ctr
            p1[r, sw_h[r]] = other_h[r] - ctr + c.unload
        else:
            p1[r, sw_h[r]] = c.unload
            p1[r, st_h[r]] = 0.0

        m = done & (old == SHIFT)
        new[m] = WAIT
        if self.guided:
            # while the gate is shut, shorten the swing leg further: the
            # weight moves on until the stance foot reads V_REF
            r = rows[m]
            p1[r, sw_h[r]] = self.p1[r, sw_h[r]] + c.wait_unload
        m = done & (old == WAIT)
        new[m] = LIFT
        r = rows[m]
        if self.guided:
            p1[r, sw_h[r]] = self.params[r, sw_h[r]] + c.lift_height
        else:
            p1[r, sw_h[r]] = c.unload + c.lift_height
        m = done & (old == LIFT)
        new[m] = SWING
        r = rows[m]
        p1[r, sw_x[r]] = np.where(self.closing[r], 0.0, c.step_length)
        m = done & (old == SWING)
        new[m] = DOWN
        r = rows[m]
        if self.guided:
            # aim at the stance foot's level, land_height short
            p1[r, sw_h[r]] = self.params[r, st_h[r]] + c.land_height
        else:
            p1[r, sw_h[r]] = c.land_height
        m = done & (old == LIFT)
        self.base_sum[m] = 0.0
        self.base_n[m] = 0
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
        self.cdur = np.where(col, self._duration()[:, None], self.cdur)
        self.clin = np.where(col, (new == PROBE)[:, None], self.clin)
