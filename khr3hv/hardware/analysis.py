"""Event analysis of a voltage log: each foot's contacts, completed steps
and transit delays by khr3hv.events (the simulation's rules), plus the
loading and unloading times a voltage shows.

Events from voltages alone (a real analyzer has no force ground truth):

- contact: V > v_contact, where v_contact is the sensor model's static V_out
  at events.CONTACT_FORCE (the simulation's contact rule mapped through the
  sensor), raised for ADC logs to at least ADC_MARGIN counts above the
  model's unloaded V_out (ADC noise would otherwise flicker it), or a value
  given by the user.
- completed step, transit delay (first sample with V > v_ref), bounces: as
  khr3hv.events defines them; a log has no foot height, so the MIN_LIFT
  test of a real lift-off is left out.
- step duration: time between successive completed-step touchdowns (both
  feet, in time order).
- loading time: touchdown to the first sample at 90 % of that contact's peak
  rise above v_contact; unloading time: last sample at that level to lift-off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from khr3hv import events
from khr3hv.events import MIN_AIR_TIME
from khr3hv.hardware.logs import Log

ADC_MARGIN = 2  # counts above the unloaded level for contact in ADC logs
PLATEAU = 0.9  # fraction of a contact's peak rise that ends loading
SIDES = ("left", "right")


def contact_threshold(params=None) -> float:
    """The sensor model's static V_out at events.CONTACT_FORCE."""
    from khr3hv.sensor import SensorParams, steady_state

    return float(steady_state(params or SensorParams(), events.CONTACT_FORCE)["V_out"])


def default_v_ref() -> float:
    from khr3hv.controllers.table2 import Table2Config

    return float(Table2Config().v_ref)


@dataclass
class FootEvents:
    """One foot's events [s]: every contact's (touchdown, lift-off) (lift-off
    nan if still in contact at the end), the completed steps' touchdowns and
    transit delays (nan: none measured), and the loading/unloading times of
    completed steps' contacts that ended in the log."""

    contacts: list[tuple[float, float]]
    steps: np.ndarray
    delays: np.ndarray
    loading: np.ndarray
    unloading: np.ndarray


@dataclass
class Analysis:
    feet: list[FootEvents]
    v_contact: np.ndarray
    v_ref: float
    touchdowns: np.ndarray  # completed steps, both feet, in time order

    def summary(self) -> dict[str, float]:
        """Metrics named as in episode.EpisodeResult.metrics, plus per-foot
        loading/unloading means."""

        def mean(a):
            a = np.asarray(a, float)
            a = a[~np.isnan(a)]
            return float(a.mean()) if len(a) else math.nan

        d = np.concatenate([f.delays for f in self.feet])
        out = {
            "steps": len(self.touchdowns),
            "mean_step_s": mean(np.diff(self.touchdowns)),
            "mean_transit_delay_s": mean(d),
            "transit_delays_measured": int((~np.isnan(d)).sum()),
        }
        for side, f in zip(SIDES, self.feet, strict=True):
            out[f"steps_{side[0]}"] = len(f.steps)
            out[f"mean_transit_delay_{side[0]}_s"] = mean(f.delays)
            out[f"mean_loading_{side[0]}_s"] = mean(f.loading)
            out[f"mean_unloading_{side[0]}_s"] = mean(f.unloading)
        return out


def foot_events(
    t: np.ndarray, v: np.ndarray, ev: events.Events, foot: int, v_contact: float
) -> FootEvents:
    """One foot's FootEvents from the detector's events and its voltage v(t)."""
    steps = ev.foot_steps(foot)
    loading, unloading = [], []
    for c in ev.contacts[foot]:
        if c.step and c.i_off is not None:
            seg = v[c.i_on : c.i_off]
            level = v_contact + PLATEAU * (seg.max() - v_contact)
            hi = np.flatnonzero(seg >= level)
            loading.append(t[c.i_on + hi[0]] - t[c.i_on])
            unloading.append(t[c.i_off] - t[c.i_on + hi[-1]])
    return FootEvents(
        contacts=[(c.t_on, c.t_off) for c in ev.contacts[foot]],
        steps=np.array([s[1] for s in steps], float),
        delays=np.array([s[2] for s in steps], float),
        loading=np.array(loading, float),
        unloading=np.array(unloading, float),
    )


def detect_foot(
    t: np.ndarray,
    v: np.ndarray,
    *,
    v_contact: float,
    v_ref: float,
    min_air: float = MIN_AIR_TIME,
) -> FootEvents:
    """Events of one foot's voltage v(t); see the module docstring. As in
    the simulation, the foot counts as in contact before the first sample:
    a log that starts in the air lifts at its first sample."""
    t, v = np.asarray(t, float), np.asarray(v, float)
    # the other foot stands, never loaded: it has no events
    stand = np.ones_like(v, bool)
    ev = events.detect(
        t,
        np.stack([v > v_contact, stand], 1),
        np.stack([v > v_ref, ~stand], 1),
        min_air=min_air,
    )
    return foot_events(t, v, ev, 0, v_contact)


def analyze(
    log: Log,
    *,
    v_contact=None,
    v_ref: float | None = None,
    params=None,
    min_air: float = MIN_AIR_TIME,
) -> Analysis:
    """Detect both feet's events in `log`. v_contact: one value or one per
    foot [V] (default: see the module docstring); v_ref [V] (default: the
    table2 controller's)."""
    if v_contact is None:
        vc = contact_threshold(params)
        if math.isfinite(log.lsb):  # ADC data: keep 2 counts above unloaded
            from khr3hv.sensor import SensorParams, steady_state

            v0 = float(steady_state(params or SensorParams(), 0.0)["V_out"])
            vc = max(vc, v0 + ADC_MARGIN * log.lsb)
    else:
        vc = v_contact
    vc = np.broadcast_to(np.asarray(vc, float), (2,)).copy()
    vr = default_v_ref() if v_ref is None else float(v_ref)
    if not np.all(np.isfinite(vc)) or not math.isfinite(vr):
        raise ValueError("v_contact and v_ref must be finite volts")
    if np.any(vc >= vr):
        raise ValueError(
            f"v_contact = {vc.tolist()} V must be below v_ref = {vr} V: "
            "contact is detected before the load reaches V_REF"
        )
    check_contact_threshold(log, vc, given=v_contact is not None)
    t, v = np.asarray(log.t, float), np.asarray(log.v, float)
    ev = events.detect(t, v > vc, v > vr, min_air=min_air)
    feet = [foot_events(t, v[:, j], ev, j, vc[j]) for j in range(2)]
    td = np.sort(np.concatenate([f.steps for f in feet]))
    return Analysis(feet=feet, v_contact=vc, v_ref=vr, touchdowns=td)


# a foot whose samples are above its contact threshold this much of the time
# while its voltage swings by SWING_V or more (it is lifted and loaded, not
# standing) never leaves the ground in the log's eyes: the threshold is below
# the unloaded level of the sensor that recorded it
ALWAYS_IN_CONTACT = 0.99
SWING_V = 0.1  # [V]: 20 ADC counts


def check_contact_threshold(log: Log, vc: np.ndarray, given: bool) -> None:
    """ValueError naming the foot, its baseline and the fix when a walking
    foot's contact threshold lies below the log's unloaded level (a sensor
    preset that does not match the sensor that recorded it)."""
    if len(log.t) < 10:
        return
    for j, side in enumerate(("left", "right")):
        v = np.asarray(log.v[:, j], float)
        above = float(np.mean(v > vc[j]))
        if above < ALWAYS_IN_CONTACT:
            continue
        base, top = np.percentile(v, [5, 95])
        if top - base < SWING_V:
            continue  # standing, or one foot always loaded: a log with no steps
        source = "--v-contact" if given else "the sensor preset's contact level"
        raise ValueError(
            f"{side} foot: {100 * above:.0f} % of the samples are above the "
            f"contact threshold {vc[j]:.4g} V ({source}), so no step can be "
            f"seen; the log's unloaded level is about {base:.4g} V: give the "
            "--sensor preset of the sensor that recorded it, or --v-contact "
            "a little above that level"
        )
