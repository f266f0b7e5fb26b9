"""Gait events: the thresholds, the fall rule and the one detector of
contacts, completed steps and transit delays, shared by the simulation's
metrics (khr3hv.episode, on force) and the hardware analyzer
(khr3hv.hardware, on voltage).

Per foot, from samples of "in contact" and "loaded past V_REF" (and, when
known, the foot's height):

- the foot counts as in contact before the first sample;
- a real lift-off: out of contact for at least MIN_AIR_TIME, from its first
  sample out of contact to the next sample, and (with heights) risen at
  least MIN_LIFT above its lift-off height; shorter or lower ones are
  bounces;
- completed step: a touchdown after a real lift-off;
- transit delay: from a completed step's touchdown to the first sample at
  which that foot is loaded past V_REF; a bounce in between does not end
  the wait, a real lift-off does (no delay for that step).

Detector works on a stream, chunk by chunk; detect() is that detector run
over a whole (n, 2) series.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from khr3hv.robot import STANDING_HEIGHT

FALL_HEIGHT_FRACTION = 0.6
FALL_TILT = math.radians(45)
CONTACT_FORCE = 0.1  # [N] on the foot pad: contact
MIN_AIR_TIME = 0.03  # [s]
MIN_LIFT = 0.005  # [m]
# times are compared with this slack: a sampled air time of exactly
# MIN_AIR_TIME is long enough despite float rounding
TIME_EPS = 1e-9  # [s]


def is_fall(torso_z, torso_zz):
    """The fall definition: torso height [m] below FALL_HEIGHT_FRACTION of
    the standing height, or its z axis's world-z component (the cosine of the
    tilt) below cos(FALL_TILT). Works on scalars and arrays."""
    # (a cosine beyond [-1, 1] compares as clipped to it: cos(FALL_TILT) is inside)
    return (np.asarray(torso_z) < FALL_HEIGHT_FRACTION * STANDING_HEIGHT) | (
        np.asarray(torso_zz) < math.cos(FALL_TILT)
    )


def in_contact(force):
    """Contact on a foot pad's force [N]."""
    return np.asarray(force) > CONTACT_FORCE


@dataclass
class Contact:
    """One contact of a foot: touchdown and lift-off [s] and sample indices
    (lift-off: the first sample out of contact; nan/None while in contact),
    and whether its touchdown completed a step."""

    t_on: float
    i_on: int
    step: bool
    t_off: float = math.nan
    i_off: int | None = None


@dataclass
class Events:
    """One run's events: per foot its contacts; the completed steps in time
    order as [foot (0 left), touchdown [s], transit delay [s] (nan: none)];
    their touchdowns; the delays in the order they were measured."""

    contacts: list[list[Contact]]
    steps: list[list]
    touchdowns: list[float]
    delays: list[float]

    def foot_steps(self, foot: int) -> list[list]:
        return [s for s in self.steps if s[0] == foot]


class Detector:
    """The events of nsim runs of two feet, fed chunk by chunk (a chunk:
    m samples; one per control tick in the simulation). touchdowns, steps,
    delays and contacts are per run, growing as samples come."""

    def __init__(self, nsim: int = 1, *, min_air: float = MIN_AIR_TIME):
        self.nsim, self.min_air = nsim, min_air
        shape = (nsim, 2)
        self.n = 0  # samples seen
        self.was_contact = np.ones(shape, bool)
        self.t_air = np.zeros(shape)  # first sample out of contact [s]
        self.z_off = np.zeros(shape)  # height at lift-off
        self.z_max = np.zeros(shape)
        self.pending = np.full(shape, np.nan)  # touchdown awaiting V_REF
        self._waiting: dict[tuple[int, int], list] = {}
        self.touchdowns: list[list[float]] = [[] for _ in range(nsim)]
        self.steps: list[list[list]] = [[] for _ in range(nsim)]
        self.delays: list[list[float]] = [[] for _ in range(nsim)]
        self.contacts: list[list[list[Contact]]] = [[[], []] for _ in range(nsim)]

    def update(self, t, contact, loaded, height=None, live=None) -> np.ndarray:
        """Feed m samples: t [s] (m,), contact and loaded (m, nsim, 2) bool,
        height [m] (m, nsim, 2) or None (unknown: no MIN_LIFT test), live
        (m, nsim) or None (all): a run not live counts no step or delay.
        Returns which samples completed a step, (m, nsim, 2)."""
        t = np.asarray(t, float)
        contact = np.array(contact, bool)  # a copy: the state keeps its last row
        loaded = np.asarray(loaded, bool)
        all_live = np.ones(self.nsim, bool)
        out = np.zeros((len(t), self.nsim, 2), bool)
        for k in range(len(t)):
            out[k] = self.sample(
                float(t[k]),
                contact[k],
                loaded[k],
                None if height is None else height[k],
                all_live if live is None else live[k],
            )
        return out

    def sample(self, t: float, contact, loaded, z=None, live=None) -> np.ndarray:
        """Feed one sample (the simulation's tick): contact and loaded
        (nsim, 2) bool, z (nsim, 2) [m] or None, live (nsim,) or None (all).
        Keeps `contact` as its state: pass an array of its own. Returns
        which feet completed a step, (nsim, 2)."""
        if live is None:
            live = np.ones(self.nsim, bool)
        air = ~self.was_contact
        land = contact & air
        land_any = land.any()
        waiting = ~np.isnan(self.pending)
        wait_any = waiting.any()
        step = land  # no landing, no step: skip the tests (most samples)
        if land_any or (wait_any and (waiting & air).any()):
            # the air run up to this sample: a real lift-off?
            real = air & (t - self.t_air >= self.min_air - TIME_EPS)
            if z is not None:
                real &= self.z_max - self.z_off >= MIN_LIFT
            # a real lift-off ends the wait for V_REF; a bounce does not
            if wait_any and real.any():
                self.pending[real] = np.nan
            step = land & real & live[:, None]
            if step.any():
                for i, j in zip(*np.nonzero(step), strict=True):
                    self.touchdowns[i].append(t)
                    rec = [int(j), t, math.nan]
                    self.steps[i].append(rec)
                    self._waiting[i, j] = rec
                    self.pending[i, j] = t
            waiting = ~np.isnan(self.pending)
            wait_any = waiting.any()
        if land_any or self.n == 0:
            opened = land | contact if self.n == 0 else land
            for i, j in zip(*np.nonzero(opened), strict=True):
                self.contacts[i][j].append(Contact(t, self.n, bool(step[i, j])))
        if wait_any:
            cross = waiting & loaded & live[:, None]
            for i, j in zip(*np.nonzero(cross), strict=True):
                d = t - self.pending[i, j]
                self.delays[i].append(d)
                self._waiting.pop((i, j))[2] = d
                self.pending[i, j] = np.nan
        lift = self.was_contact & ~contact
        if lift.any():
            self.t_air[lift] = t
            if z is not None:
                self.z_off[lift] = z[lift]
                self.z_max[lift] = z[lift]
            if self.n > 0:  # the contact before the first sample is not logged
                for i, j in zip(*np.nonzero(lift), strict=True):
                    c = self.contacts[i][j][-1]
                    c.t_off, c.i_off = t, self.n
        if z is not None:
            np.maximum(self.z_max, z, out=self.z_max, where=~contact)
        self.was_contact = contact
        self.n += 1
        return step

    def events(self, i: int = 0) -> Events:
        return Events(
            self.contacts[i], self.steps[i], self.touchdowns[i], self.delays[i]
        )


def detect(t, contact, loaded, height=None, *, min_air=MIN_AIR_TIME) -> Events:
    """Events of one run from (n, 2) per-foot series: contact and loaded
    (past V_REF) bool, height [m] or None. The Detector fed all at once."""
    d = Detector(1, min_air=min_air)
    d.update(
        t,
        np.asarray(contact, bool)[:, None],
        np.asarray(loaded, bool)[:, None],
        None if height is None else np.asarray(height, float)[:, None],
    )
    return d.events(0)
