"""Controller logic on synthetic voltage sequences (no physics)."""

import inspect
import math

import numpy as np
import pytest
from khr3hv.controllers import _gait as g
from khr3hv.controllers import _kinematics as kin

from khr3hv import controllers, robot

LOW, HIGH = 0.60, 0.85  # double- and single-support readouts [V]


OFF = 0.45  # an unloaded foot [V]


DT = 0.01


AIR = (g.LIFT, g.SWING, g.DOWN, g.PROBE)


def run(ctl, volts_fn, seconds):
    """Drive ctl with volts_fn(t, ctl) -> (nsim, 2) and log phase/stance."""
    log = []
    for k in range(round(seconds / DT)):
        t = k * DT
        ctrl = ctl.step(volts_fn(t, ctl), t)
        log.append((t, ctl.phase.copy(), ctl.stance.copy(), ctrl))
    return log


def loaded_stance(t, ctl, ground=0.0):
    """The foot the controller shifted onto reads HIGH once the shift is done
    and while the other is up; a swing foot reads OFF in the air and LOW once
    its lift param is down to `ground` [m] (flat ground: 0)."""
    v = np.full((ctl.nsim, 2), LOW)
    rows = np.arange(ctl.nsim)
    single = (ctl.phase == g.WAIT) | np.isin(ctl.phase, AIR)
    v[rows[single], ctl.stance[single]] = HIGH
    swing = 1 - ctl.stance
    h = ctl.params[rows, np.where(swing == g.LEFT, kin.HL, kin.HR)]
    up = np.isin(ctl.phase, AIR) & (h > ground + 1e-9)
    v[rows[up], swing[up]] = OFF
    return v


def test_registry():
    assert {"table2", "open-loop"} <= set(controllers.names())
    c = controllers.make("table2", 4, v_ref=0.7)
    assert c.config.v_ref == 0.7 and c.nsim == 4
    assert isinstance(c, controllers.Controller)
    with pytest.raises(ValueError, match="unknown controller"):
        controllers.make("nope", 1)
    with pytest.raises(TypeError):
        controllers.make("table2", 1, config=controllers.OpenLoopConfig())


def test_step_signature_takes_only_samples_and_time():
    # the sensors the robot has (foot voltages, the IMU for the balance
    # layer) and time; the pacing gate sees only the foot voltages
    for name in controllers.names():
        cls = controllers._base._lookup(name)[0]
        params = list(inspect.signature(cls.step).parameters)
        assert params == ["self", "v_adc", "t", "imu"], name
        assert list(inspect.signature(cls.gate).parameters) == ["self", "v_adc", "t"]


def test_batch_shapes_and_stable_start():
    c = controllers.make("table2", 7)
    ctrl = c.reset()
    assert ctrl.shape == (7, robot.NJOINT)
    np.testing.assert_allclose(
        ctrl[3], robot.ctrl_vector(robot.STABLE_CTRL), atol=1e-12
    )
    out = c.step(np.full((7, 2), LOW), 0.0)
    assert out.shape == (7, robot.NJOINT)
    with pytest.raises(ValueError, match="shape"):
        c.step(np.zeros((6, 2)), 0.0)


def test_ik_round_trip():
    x = np.array([-0.02, 0.0, 0.025])
    h = np.array([0.0, 0.02, 0.01])
    hip, knee, ankle = controllers.leg_ik(x, h, robot.STABLE_BEND)
    # forward kinematics of the sagittal chain
    xa = -kin.THIGH * np.sin(hip) - kin.SHANK * np.sin(hip + knee)
    za = kin.THIGH * np.cos(hip) + kin.SHANK * np.cos(hip + knee)
    z0 = (kin.THIGH + kin.SHANK) * np.cos(robot.STABLE_BEND)
    np.testing.assert_allclose(xa, x, atol=1e-12)
    np.testing.assert_allclose(z0 - za, h, atol=1e-12)
    np.testing.assert_allclose(hip + knee + ankle, 0, atol=1e-12)  # flat foot


def test_table2_waits_below_vref():
    """Both feet at the double-support reading: never lifts a leg."""
    c = controllers.make("table2", 3)
    log = run(c, lambda t, ctl: np.full((3, 2), LOW), 5.0)
    phases = np.array([p for _, p, _, _ in log])
    assert (phases <= g.WAIT).all()
    assert (phases[-1] == g.WAIT).all()


def test_table2_decision_rule():
    """V_L > V_REF moves the right leg; V_R > V_REF moves the left leg."""
    c = controllers.make("table2", 2)
    c.reset()
    t = 0.0
    while not (c.phase == g.WAIT).all():
        c.step(np.full((2, 2), LOW), t)
        t += DT
    assert (c.stance == g.LEFT).all()  # the first shift is onto the left foot
    # sim 0: left loaded; sim 1: only the right foot (wrong one) loaded
    v = np.array([[HIGH, LOW], [LOW, HIGH]])
    for _ in range(c.config.gate_samples):  # the gate needs this many samples
        assert (c.phase == g.WAIT).all()
        c.step(v, t)
        t += DT
    assert c.phase[0] == g.LIFT and c.phase[1] == g.WAIT
    # the right leg lifts in sim 0: its lift param rises, the left's does not
    for _ in range(20):
        t += DT
        c.step(v, t)
    assert c.params[0, kin.HR] > c.params[0, kin.HL] + 0.01
    assert c.params[1, kin.HR] < 0.01  # still waiting


def test_n_steps_then_return_to_stable():
    n = 3
    c = controllers.make("table2", 2, n_steps=n)
    log = run(c, loaded_stance, 20.0)
    phases = np.array([p for _, p, _, _ in log])
    stances = np.array([s for _, _, s, _ in log])
    assert (phases[-1] == g.DONE).all()
    # lifts: n steps plus the closing step, alternating right, left, ...
    lifts = np.nonzero((phases[1:, 0] == g.LIFT) & (phases[:-1, 0] != g.LIFT))[0] + 1
    assert len(lifts) == n + 1
    swing = 1 - stances[lifts, 0]
    assert list(swing) == [g.RIGHT if i % 2 == 0 else g.LEFT for i in range(n + 1)]
    np.testing.assert_allclose(
        log[-1][3][0], robot.ctrl_vector(robot.STABLE_CTRL), atol=1e-12
    )
    assert (c.steps == n).all()


def test_sensor_timing_changes_gait_timing():
    """A later threshold crossing delays the lift by the same time."""

    def delayed(delay):
        def fn(t, ctl):
            v = np.full((ctl.nsim, 2), LOW)
            w = (ctl.phase == g.WAIT) & (t - ctl.t0 >= delay - 1e-9)
            v[w, ctl.stance[w]] = HIGH
            return v

        return fn

    first_lift = []
    for delay in (0.0, 0.3):
        log = run(controllers.make("table2", 1), delayed(delay), 4.0)
        first_lift.append(next(t for t, p, _, _ in log if p[0] == g.LIFT))
    assert first_lift[1] - first_lift[0] == pytest.approx(0.3, abs=DT + 1e-9)


def wait_all(c, t=0.0, imu=None):
    """Step every simulation into WAIT (both feet reading LOW); imu: the
    samples each tick when the balance layer asks for them."""
    while not (c.phase == g.WAIT).all():
        c.step(np.full((c.nsim, 2), LOW), t, imu)
        t += DT
    return t


def test_gate_needs_consecutive_samples():
    """A spike shorter than gate_samples does not lift the leg, and an
    interrupted run starts counting again."""
    c = controllers.make("table2", 1, gate_samples=3)
    t = wait_all(c)
    for v in (HIGH, HIGH, LOW, HIGH, HIGH):
        c.step(np.array([[v, LOW]]), t)
        t += DT
        assert c.phase[0] == g.WAIT
    c.step(np.array([[HIGH, LOW]]), t)
    assert c.phase[0] == g.LIFT
    with pytest.raises(ValueError, match="gate_samples"):
        controllers.Table2Config(gate_samples=0)
    with pytest.raises(ValueError, match="gate_samples"):
        controllers.Table2Config(gate_samples=2.0)


def test_gate_read_during_the_shift():
    """gate_from < 1: a loaded stance foot lifts the leg already in the
    shift, not before gate_from of it; the shift's roll and forward blend
    finish on their own clock during the lift."""
    c = controllers.make("table2", 2, gate_from=0.8, gate_samples=1)
    cfg = c.config
    t, shift_start, lifted, at_end = 0.0, None, [None, None], None
    while at_end is None:
        if shift_start is None and (c.phase == g.SHIFT).all():
            shift_start = t
        v = np.full((2, 2), LOW)
        v[0, g.LEFT] = HIGH  # sim 0: the stance foot reads loaded throughout
        c.step(v, t)
        for i in range(2):
            if lifted[i] is None and c.phase[i] == g.LIFT:
                lifted[i] = t
        if shift_start is not None and t - shift_start >= cfg.shift_time - 1e-9:
            at_end = (c.phase.copy(), c.params.copy())
        t += DT
    # sim 0 lifts at gate_from of the shift; sim 1 (LOW) never lifts
    assert lifted[0] - shift_start == pytest.approx(0.8 * cfg.shift_time, abs=DT)
    assert lifted[1] is None and at_end[0][1] == g.WAIT
    # at the full shift time sim 0's roll has just reached its target while
    # the leg is up (lift, swing)
    phase, params = at_end
    assert phase[0] in (g.LIFT, g.SWING)
    assert params[0, kin.ROLL] == pytest.approx(cfg.shift_roll, abs=1e-12)
    assert params[0, kin.HR] > cfg.unload + 0.5 * cfg.lift_height
    assert params[1, kin.ROLL] == pytest.approx(cfg.shift_roll, abs=1e-12)
    with pytest.raises(ValueError, match="gate_from"):
        controllers.Table2Config(gate_from=1.5)


def test_open_loop_ignores_sensors():
    a = controllers.make("open-loop", 2, n_steps=2)
    b = controllers.make("open-loop", 2, n_steps=2)
    rng = np.random.default_rng(0)
    for k in range(800):
        t = k * DT
        ua = a.step(np.full((2, 2), LOW), t)
        ub = b.step(rng.uniform(0, 5, (2, 2)), t)
        np.testing.assert_array_equal(ua, ub)
    assert (a.phase == g.DONE).all()


def test_open_loop_dwell():
    c = controllers.make("open-loop", 1, dwell_time=0.25)
    log = run(c, lambda t, ctl: np.full((1, 2), LOW), 3.0)
    t_wait = next(t for t, p, _, _ in log if p[0] == g.WAIT)
    t_lift = next(t for t, p, _, _ in log if p[0] == g.LIFT)
    assert t_lift - t_wait == pytest.approx(0.25, abs=DT + 1e-9)


def test_config_validation():
    with pytest.raises(ValueError, match="shift_roll"):
        controllers.Table2Config(shift_roll=0.3)
    with pytest.raises(ValueError, match="v_ref"):
        controllers.Table2Config(v_ref=6.0)
    with pytest.raises(ValueError, match="n_steps"):
        controllers.Table2Config(n_steps=-1)


def test_land_height_and_crouch():
    """The swing foot is put down land_height above the ground height; crouch
    lowers both feet' targets (hip down) after the settle phase."""
    c = controllers.make("table2", 1, land_height=0.002, crouch=0.005)
    t = 0.0
    c.reset()
    while c.phase[0] != g.SHIFT:
        c.step(np.full((1, 2), 0.6), t)
        t += DT
    assert c.params[0, kin.CROUCH] == pytest.approx(1.0, abs=0.01)
    _, knee, _ = kin.leg_ik(np.zeros(1), np.array([0.005]), c.config.bend)
    assert c.ctrl[0, kin._JOINT["left_knee"]] == pytest.approx(knee[0], abs=0.02)
    assert knee[0] > 2 * c.config.bend
    while c.phase[0] != g.DOWN:
        c.step(np.array([[4.0, 0.0]]), t)
        t += DT
    for _ in range(round(c.config.down_time / DT) - 1):
        c.step(np.array([[4.0, 0.0]]), t)
        t += DT
    assert c.params[0, kin.HR] == pytest.approx(0.002, abs=5e-4)
    with pytest.raises(ValueError, match="crouch"):
        controllers.Table2Config(crouch=0.05)
    with pytest.raises(ValueError, match="land_height"):
        controllers.Table2Config(land_height=0.1)


def test_touchdown_stops_at_contact_and_holds_without():
    """table2's swing foot goes down until its own sample rises touch_margin
    above its unloaded (SWING) level: an early touch ends DOWN at once; a
    foot that never reports contact is lowered (PROBE) to probe_depth below
    the stance foot and then held there (HOLD): the weight never shifts onto
    it (no blind step), the robot keeps its stance."""
    c = controllers.make("table2", 2)
    t, touch = 0.0, [None, None]
    shifted_blind = False
    while t < 10:
        v = loaded_stance(t, c, ground=0.008)  # sim 0: ground 8 mm up
        if c.phase[1] in (g.DOWN, g.PROBE):
            v[1, 1] = OFF  # sim 1: never touches
        c.step(v, t)
        for i in range(2):
            if touch[i] is None and c.steps[i] == 1:
                touch[i] = (t, c.p0[i, kin.HR])
        shifted_blind |= c.phase[1] == g.SHIFT and c.steps[1] > 0
        t += DT
    # sim 0 touched 8 mm up, early in DOWN, and walked on
    assert touch[0] is not None and c.steps[0] >= 2
    assert touch[0][1] == pytest.approx(0.008, abs=2e-3)
    # sim 1 probed and holds its stance at the probe's bottom
    assert touch[1] is None and not shifted_blind and c.phase[1] == g.HOLD
    assert c.params[1, kin.HR] == pytest.approx(-c.config.probe_depth, abs=1e-3)
    held = c.ctrl[1].copy()
    c.step(np.array([[LOW, LOW], [0.9, 0.9]]), t)
    np.testing.assert_allclose(c.ctrl[1], held)


def test_with_the_balance_layer_a_lost_foot_steps_again_shorter():
    """balance = "imu": a foot that probes to probe_depth untouched is
    lifted and put down again half as far ahead, sensed as before; after
    MAX_RETRIES such steps the robot holds its stance as without the layer."""
    c = controllers.make("table2", 1, {"balance": "imu"})
    imu = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 9.81]])
    t, reach, lifts = 0.0, [], 0
    prev = c.phase[0]
    while t < 12 and c.phase[0] != g.HOLD:
        v = loaded_stance(t, c)
        if c.phase[0] in (g.DOWN, g.PROBE):
            v[0, 1] = OFF  # the right foot never touches
        c.step(v, t, imu)
        if c.phase[0] == g.SWING and prev != g.SWING:
            reach.append(c.p1[0, kin.XR])
        lifts += c.phase[0] == g.LIFT and prev == g.PROBE
        prev = c.phase[0]
        t += DT
    assert c.phase[0] == g.HOLD and c.steps[0] == 0
    assert lifts == g.MAX_RETRIES and len(reach) == 1 + g.MAX_RETRIES
    np.testing.assert_allclose(reach[1:], [reach[0] / 2, reach[0] / 4])


def _first_swing(balance, tilt_roll=0.0, scuff_ticks=(4,)):
    """Drive one table2 through its first swing with the swing foot reading
    ground contact at the given ticks of each SWING (a scuff early in the
    swing); the IMU reads the body rolled by tilt_roll [rad] after the
    calibration. Returns the phases seen from the first SWING on."""
    c = controllers.make("table2", 1, {"balance": balance})
    still = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 9.81]])
    tilted = np.array([[0.0, 0.0, 0.0, 0.0, 9.81 * math.sin(tilt_roll),
                        9.81 * math.cos(tilt_roll)]])  # fmt: skip
    t, k_swing, seen = 0.0, 0, []
    while t < 6 and c.steps[0] == 0:
        v = loaded_stance(t, c)
        if c.phase[0] == g.SWING:
            if k_swing in scuff_ticks:
                v[0, 1 - c.stance[0]] = HIGH
            k_swing += 1
        else:
            k_swing = 0
        imu = still if t < 0.5 else tilted
        c.step(v, t, imu if balance == "imu" else None)
        if seen or c.phase[0] == g.SWING:
            seen.append(int(c.phase[0]))
        t += DT
    return c, seen


def test_with_the_balance_layer_a_scuffed_swing_is_lifted_again():
    """balance = "imu": a swing foot that touches in the first part of its
    swing with the body upright is lifted again (once a step) instead of
    landing where it started; touching again it lands. Tilted (the body
    tipping onto that foot), or without the layer, it lands at once."""
    early = g.SCUFF_FRACTION * controllers.Table2Config().swing_time / DT

    def relifts(seen):
        pairs = zip(seen[:-1], seen[1:], strict=True)
        return sum(a == g.SWING and b == g.LIFT for a, b in pairs)

    c, seen = _first_swing("imu")
    assert seen[0] == g.SWING and seen.index(g.LIFT) <= early
    assert relifts(seen) == g.MAX_SCUFFS and seen[-1] == g.SHIFT
    assert c.steps[0] == 1 and c.scuffs[0] == 0  # reset for the next step
    for balance, roll in (("imu", 3 * g.SCUFF_TILT), ("none", 0.0)):
        c, seen = _first_swing(balance, tilt_roll=roll)
        assert g.LIFT not in seen and c.steps[0] == 1, balance
        assert seen.index(g.SHIFT) <= early  # landed where it was


def test_open_loop_puts_the_foot_down_on_its_clock():
    """open-loop never probes: DOWN ends after down_time whatever the feet
    read, and the next shift starts."""
    c = controllers.make("open-loop", 1)
    log = run(c, lambda t, ctl: np.full((1, 2), OFF), 6.0)
    phases = np.array([p[0] for _, p, _, _ in log])
    assert not np.isin(phases, (g.PROBE, g.HOLD)).any()
    assert c.steps[0] >= 2


def test_gate_shut_shortens_the_swing_leg_then_holds():
    """While the stance foot reads below V_REF the swing leg shortens
    wait_unload more over wait_unload_time (the weight moves on), then it
    stays there: no lift without the gate."""
    c = controllers.make("table2", 1)
    cfg = c.config
    t = wait_all(c)
    h0 = c.params[0, kin.HR]
    for _ in range(round(2 * cfg.wait_unload_time / DT)):
        c.step(np.full((1, 2), LOW), t)
        t += DT
    assert c.phase[0] == g.WAIT
    assert c.params[0, kin.HR] - h0 == pytest.approx(cfg.wait_unload, abs=1e-5)
    assert cfg.unload + cfg.wait_unload == pytest.approx(c.params[0, kin.HR])


def test_with_the_balance_layer_a_shut_gate_unloads_on_up_to_the_lift_top():
    """balance = "imu": a gate still shut after the wait's unloading (a swing
    foot propped on a bump) shortens the swing leg on at unload_speed up to
    the lift's usual top (UNLOAD) and never lifts without the gate; once the
    stance foot reads V_REF the lift goes no higher than from a short wait."""
    c = controllers.make("table2", 2, {"balance": "imu"})
    cfg = c.config
    imu = np.tile([0.0, 0.0, 0.0, 0.0, 0.0, 9.81], (2, 1))
    t = t_wait = wait_all(c, imu=imu)
    top = cfg.unload + cfg.wait_unload + cfg.lift_height
    hs, phases = [], []
    for _ in range(round((cfg.wait_unload_time + 3.0) / DT)):
        c.step(np.full((2, 2), LOW), t, imu)
        hs.append(c.params[0, kin.HR])
        phases.append(c.phase[0])
        t += DT
    phases, hs = np.array(phases), np.array(hs)
    assert not np.isin(phases, (g.LIFT, g.SWING)).any()
    k = int(np.argmax(phases == g.UNLOAD))  # the wait's clock ran out
    assert k * DT == pytest.approx(cfg.wait_unload_time, abs=DT + 1e-9)
    assert hs[k - 1] == pytest.approx(cfg.unload + cfg.wait_unload, abs=1e-4)
    # linear at unload_speed, then held at the top
    n = 50
    assert (hs[k + n] - hs[k]) / (n * DT) == pytest.approx(cfg.unload_speed, rel=0.03)
    assert hs.max() == pytest.approx(top, abs=1e-9) and hs[-1] == hs.max()
    assert c.config.balance == "imu" and t - t_wait > cfg.wait_unload_time + 2.5
    # the gate opens for sim 0 only: lift to the top, not above; sim 1 waits
    v = np.full((2, 2), LOW)
    v[0, g.LEFT] = HIGH
    peak = 0.0
    for _ in range(round((cfg.lift_time + cfg.swing_time) / DT)):
        c.step(v, t, imu)
        peak = max(peak, c.params[0, kin.HR])
        t += DT
    assert c.phase[0] in (g.SWING, g.DOWN) and c.phase[1] == g.UNLOAD
    assert peak == pytest.approx(top, abs=1e-9)
    # without the layer the gait keeps the paper's wait: no UNLOAD
    plain = controllers.make("table2", 1)
    t = wait_all(plain)
    for _ in range(round(3.0 / DT)):
        plain.step(np.full((1, 2), LOW), t)
        t += DT
    assert plain.phase[0] == g.WAIT
    with pytest.raises(ValueError, match="unload_speed"):
        controllers.make("table2", 1, {"balance": "imu", "unload_speed": 0.0})


def test_with_the_balance_layer_a_body_rolled_onto_the_swing_foot_is_pushed_back():
    """balance = "imu": while the gate is shut and the tilt reads the body
    rolled more than push_roll towards the swing foot, the swing leg
    lengthens at unload_speed up to push_length (that raises its hip: the
    body rolls back over the stance foot); rolled the other way, nothing;
    the lift ends it."""
    c = controllers.make("table2", 2, {"balance": "imu"})
    cfg = c.config
    level = np.tile([0.0, 0.0, 0.0, 0.0, 0.0, 9.81], (2, 1))
    t = wait_all(c, imu=level)
    assert (c.stance == g.LEFT).all() and not c.push.any()
    # positive roll: the right side down, towards the right (swing) foot
    roll = np.array([0.1, -0.1])
    imu = level.copy()
    imu[:, 4], imu[:, 5] = 9.81 * np.sin(roll), 9.81 * np.cos(roll)
    pushes, tilts, times = [], [], []
    for i in range(200):  # uneven ticks: the push grows with the time passed
        c.step(np.full((2, 2), LOW), t, imu)
        pushes.append(c.push.copy())
        tilts.append(c.balance.filter.tilt[:, 0].copy())
        times.append(t)
        t += DT * (1 + i % 2)
    pushes, tilts, times = np.array(pushes), np.array(tilts), np.array(times)
    assert (pushes[:, 1] == 0).all()
    # it grows from the tick after the tilt passed push_roll, at unload_speed
    k = int(np.argmax(tilts[:, 0] > cfg.push_roll))
    assert 0 < k and pushes[k, 0] == 0 and pushes[k + 1, 0] > 0
    assert pushes[k + 21, 0] - pushes[k + 1, 0] == pytest.approx(
        (times[k + 21] - times[k + 1]) * cfg.unload_speed
    )
    assert pushes[-1, 0] == pytest.approx(cfg.push_length)
    assert c.state()["push"].tolist() == pushes[-1].tolist()
    # on the targets only: the posture (and the touchdown heights read from
    # it) is the gait's own
    np.testing.assert_array_equal(c.params[0], c.params[1])
    # the right (swing) leg straighter than in the sim rolled the other way;
    # the stance leg the same
    knee = [robot.ACTUATOR_NAMES.index(f"{s}_knee") for s in ("right", "left")]
    assert c.ctrl[0, knee[0]] < c.ctrl[1, knee[0]] - 0.05
    assert c.ctrl[0, knee[1]] == c.ctrl[1, knee[1]]
    # the gate opens for sim 0: the lift ends the push (its targets are the gait's)
    v = np.full((2, 2), LOW)
    v[0, g.LEFT] = HIGH
    for _ in range(cfg.gate_samples + 2):
        c.step(v, t, imu)
        t += DT
    assert c.phase[0] == g.LIFT and c.push[0] == 0
    c.reset()
    assert not c.push.any() and not c.state()["push"].any()
    with pytest.raises(ValueError, match=r"push_length = 0.05 .* in \[0, 0.03\] m"):
        controllers.make("table2", 1, {"balance": "imu", "push_length": 0.05})


def test_lean_meets_the_com_target():
    """The upper-body lean is solved from the model's centre of mass: with
    the other foot up, the CoM is com_target outboard of the stance ankle
    roll axis, for either stance foot; a target out of reach is refused."""
    for com in (0.009, 0.012):
        cfg = controllers.Table2Config(com_target=com)
        p = np.zeros(kin.NPARAM)
        p[kin.ROLL], p[kin.LEAN], p[kin.HR], p[kin.CROUCH] = (
            cfg.shift_roll,
            cfg.lean,
            cfg.lift_height,
            1.0,
        )
        assert kin.com_in_sole(p, cfg.bend, "left")[1] == pytest.approx(com, abs=1e-5)
        q = p.copy()
        q[kin.ROLL], q[kin.LEAN], q[kin.HR], q[kin.HL] = (
            -p[kin.ROLL],
            -p[kin.LEAN],
            0,
            p[kin.HR],
        )
        assert -kin.com_in_sole(q, cfg.bend, "right")[1] == pytest.approx(com, abs=1e-4)
    lo, hi = kin.com_range(cfg.shift_roll, cfg.bend, cfg.lift_height)
    assert lo < 0.012 < hi
    assert controllers.Table2Config(com_target=lo - 1e-3).lean == 0.0
    with pytest.raises(ValueError, match="com_target"):
        controllers.Table2Config(com_target=0.03)


def test_lean_keeps_the_swing_foot_height():
    """The lean turns the pelvis about the stance hip; the swing leg is
    lengthened by what that raises its hip, so its foot stays where the
    lift put it (model kinematics, foot flat)."""
    import mujoco

    m, d = kin._com_model()

    def swing_sole_z(lean):
        p = np.zeros(kin.NPARAM)
        p[kin.ROLL], p[kin.LEAN], p[kin.HR], p[kin.CROUCH] = 0.1, lean, 0.01, 1.0
        q = kin.targets(p[None], 0.4)[0]
        d.qpos[:] = m.key("stable").qpos
        for i, n in enumerate(robot.ACTUATOR_NAMES):
            d.qpos[m.joint(n).qposadr[0]] = q[i]
        mujoco.mj_kinematics(m, d)
        left, right = (m.body(robot.SOLE_BODIES[s]).id for s in robot.SIDES)
        rot = d.xmat[left].reshape(3, 3)  # the stance sole is the ground's frame
        return (rot.T @ (d.xpos[right] - d.xpos[left]))[2]

    assert swing_sole_z(0.2) == pytest.approx(swing_sole_z(0.0), abs=1.5e-3)


def test_touch_while_swinging_lands_the_foot_where_it_is():
    """A swing foot that reports contact mid-swing (a bump, or the body
    tipping onto it) is landed there: the next shift starts at once, with
    that foot short of step_length."""
    c = controllers.make("table2", 1)
    t, caught_at = 0.0, None
    while t < 5 and caught_at is None:
        v = loaded_stance(t, c)
        mid = c.phase[0] == g.SWING and c.params[0, kin.XR] > 0.4 * c.config.step_length
        if mid:
            v[0, 1] = LOW  # the right foot meets the ground half-way
        phase = c.phase[0]
        c.step(v, t)
        if mid and phase == g.SWING and c.phase[0] == g.SHIFT:
            caught_at = t
        t += DT
    assert caught_at is not None and c.steps[0] == 1
    # the shift keeps that foot planted where it touched: relative to the
    # new stance foot (right) the left foot ends behind by the caught x
    x_caught = c.p0[0, kin.XR]
    assert 0.4 * c.config.step_length < x_caught < c.config.step_length
    assert c.p1[0, kin.XR] == 0.0
    assert c.p1[0, kin.XL] == pytest.approx(-x_caught, abs=1e-9)


def test_a_sensed_sequencer_must_define_touched():
    class Blind(g.Sequencer):
        sensed = True

        def gate(self, v_adc, t):
            return np.ones(self.nsim, bool)

    with pytest.raises(TypeError, match="touched"):
        Blind(nsim=1, config=controllers.Table2Config())


def test_gait_fields_declared_and_docs_tables_are_generated():
    import dataclasses
    import pathlib

    from khr3hv import fields

    for cls in (controllers.Table2Config, controllers.OpenLoopConfig):
        declared = fields.limits(cls)
        assert [f.name for f in dataclasses.fields(cls)] == list(declared), cls
        assert all(lim.help and lim.kind for lim in declared.values()), cls

    def own(cls, base):
        inherited = {f.name for f in dataclasses.fields(base)}
        rows = fields.markdown_table(cls).splitlines()[2:]
        return [r for r in rows if r.split("`")[1] not in inherited]

    gait = fields.markdown_table(controllers.GaitConfig).splitlines()[:2]
    gait += own(controllers.GaitConfig, controllers.BalanceFields)
    gait += own(controllers.Table2Config, controllers.GaitConfig)
    gait += own(controllers.OpenLoopConfig, controllers.GaitConfig)
    doc = (pathlib.Path(__file__).parents[1] / "docs" / "gait.md").read_text()
    assert fields.markdown_table(controllers.BalanceFields) in doc
    assert "\n".join(gait) in doc
    # one message format, the field's range in it
    with pytest.raises(
        ValueError, match=r"^bend = 0.9 is out of range: .*\[0.1, 0.8\] rad"
    ):
        controllers.Table2Config(bend=0.9)
