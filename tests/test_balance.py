"""The torso IMU (khr3hv.imu), the tilt filter and the balance layer
(controllers._balance): the datasheet's numbers, the filter against a known
rotation with the part's errors, and the sign of every correction."""

import math

import mujoco
import numpy as np
import pytest
from khr3hv.controllers import Balance, BalanceFields, TiltFilter, accel_tilt

from khr3hv import controllers, robot, scene
from khr3hv.imu import IMU, G, IMUConfig, period_means
from khr3hv.mcu import ADCConfig


def test_datasheet_resolution_and_saturation():
    c = IMUConfig()
    lsb = c.lsb()
    # MPU-6050: 131 LSB per deg/s at +-250 deg/s, 16384 LSB/g at +-2 g
    assert 1 / math.degrees(lsb[0]) == pytest.approx(131.072)
    assert G / lsb[3] == pytest.approx(16384)
    ideal = IMUConfig(
        gyro_noise=0, accel_noise=0, gyro_bias=0, accel_bias=0, scale_error=0
    )
    imu = IMU(ideal, nsim=2)
    counts, si = imu.read(np.array([[0.1, 0, 0], [100.0, 0, 0]]), np.zeros((2, 3)))
    assert counts[0, 0] == round(0.1 / lsb[0]) and si[0, 0] == pytest.approx(
        0.1, abs=lsb[0]
    )
    assert counts[1, 0] == 2**15 - 1  # saturates at full scale
    with pytest.raises(ValueError, match="gyro_noise = -1.0 is out of range"):
        IMUConfig(gyro_noise=-1.0)
    with pytest.raises(ValueError, match=r"expected \(2, 3\) each"):
        imu.read(np.zeros((2, 2)), np.zeros((2, 3)))


def test_errors_are_the_episodes_own_and_within_tolerance():
    c = IMUConfig()
    a = IMU(c, nsim=3, seed=[4, 5, 6])
    b = IMU(c, nsim=1, seed=5)
    np.testing.assert_array_equal(a.bias[1], b.bias[0])  # not the batch's
    tol = np.repeat([c.gyro_bias, c.accel_bias], 3)
    assert np.all(np.abs(a.bias) <= tol) and np.any(np.abs(a.bias) > tol / 10)
    assert np.all(np.abs(a.scale - 1) <= c.scale_error)
    still = np.zeros((3, 3)), np.tile([0, 0, G], (3, 1))
    x = np.stack([a.read(*still)[1] for _ in range(2000)])
    np.testing.assert_allclose(x[..., 0].std(0), c.gyro_noise, rtol=0.1)
    np.testing.assert_allclose(x[..., 3].std(0), c.accel_noise, rtol=0.1)


def test_period_means_of_a_steady_rotation():
    # constant rate w about a tilted axis over one period: the mean rate is w
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    w, T = 1.7, 0.01
    q0 = np.array([[math.cos(0.1), math.sin(0.1), 0, 0]])
    turn = np.concatenate([[math.cos(w * T / 2)], axis * math.sin(w * T / 2)])
    q1 = np.zeros((1, 4))
    mujoco.mju_mulQuat(q1[0], q0[0], turn)  # body-frame rotation
    gyro, acc = period_means(q0, q1, np.zeros((1, 3)), np.zeros((1, 3)), T)
    np.testing.assert_allclose(gyro[0], w * axis, rtol=1e-9)
    # at rest the specific force is gravity in the sensor frame (roll 0.2 rad)
    np.testing.assert_allclose(
        accel_tilt(acc)[0], [0.2 + w * T * axis[0], 0], atol=0.02
    )


def test_period_means_match_mujocos_quaternion_math_on_a_batch():
    # random attitudes and velocity changes, with a sign-flipped end
    # quaternion (the same attitude: the short way round) and no rotation
    rng = np.random.default_rng(3)
    n, T = 9, 0.01
    q0 = rng.normal(size=(n, 4))
    q0 /= np.linalg.norm(q0, axis=1, keepdims=True)
    q1 = q0 + rng.normal(size=(n, 4)) * 0.05
    q1 /= np.linalg.norm(q1, axis=1, keepdims=True)
    q1[1] = -q1[1]
    q1[2] = q0[2]
    v0, v1 = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    gyro, acc = period_means(q0, q1, v0, v1, T)
    for i in range(n):
        conj, dq, rate = np.zeros(4), np.zeros(4), np.zeros(3)
        mujoco.mju_negQuat(conj, q0[i])
        mujoco.mju_mulQuat(dq, conj, q1[i])
        mujoco.mju_quat2Vel(rate, dq if dq[0] >= 0 else -dq, T)
        np.testing.assert_allclose(gyro[i], rate, rtol=1e-9, atol=1e-12)
        inv, f = np.zeros(4), np.zeros(3)
        mujoco.mju_negQuat(inv, q1[i])
        mujoco.mju_rotVecQuat(f, (v1[i] - v0[i]) / T + [0, 0, G], inv)
        np.testing.assert_allclose(acc[i], f, rtol=1e-12, atol=1e-9)
    assert not gyro[2].any()


def _rotation_about_x_then_y(roll, pitch):
    """Specific force (n, 3) and body rates (n, 3) of a body at rest in
    gravity whose ZYX roll and pitch follow the arrays roll(t), pitch(t)."""
    g_body = np.stack(
        [-np.sin(pitch), np.cos(pitch) * np.sin(roll), np.cos(pitch) * np.cos(roll)], -1
    )
    return G * g_body


def test_tilt_filter_tracks_a_known_rotation_with_bias_and_noise():
    # the torso stands still 0.3 s, then rolls to 0.2 rad and pitches to -0.1
    # rad at a known rate; the MPU-6050's worst-case errors are drawn
    T = 0.01
    t = np.arange(0, 3.0, T)
    ramp = np.clip((t - 0.5) / 1.0, 0, 1)
    roll, pitch = 0.2 * ramp, -0.1 * ramp
    droll = np.gradient(roll, T)
    dpitch = np.gradient(pitch, T)
    # body rates of ZYX angles with no yaw: wx = droll - sin(pitch) dyaw, etc.
    wx = droll
    wy = np.cos(roll) * dpitch
    wz = -np.sin(roll) * dpitch
    acc = _rotation_about_x_then_y(roll, pitch)
    n = 8
    imu = IMU(IMUConfig(), nsim=n, seed=list(range(n)))
    f = TiltFilter(n, tau=1.0, calib_time=0.2)
    err = []
    for k in range(len(t)):
        gyro = np.tile([wx[k], wy[k], wz[k]], (n, 1))
        _, si = imu.read(gyro, np.tile(acc[k], (n, 1)))
        tilt, rate = f.update(si, t[k])
        if t[k] > 0.3:
            err.append(np.abs(tilt - [roll[k], pitch[k]]).max())
            assert np.abs(rate - [droll[k], dpitch[k]]).max() < 0.02  # rad/s
    # a 20 deg/s zero-rate error would reach 0.35 rad in 1 s: calibrated out
    assert max(err) < 0.01  # rad
    assert f.ready and np.abs(f.gyro_zero - imu.bias[:, :3]).max() < 0.005


def test_tilt_filter_is_silent_until_calibrated_and_checks_shape():
    f = TiltFilter(2, tau=1.0, calib_time=0.2)
    still = np.tile([0.3, 0, 0, 0, 0, G], (2, 1))  # a gyro offset
    for k in range(20):
        tilt, rate = f.update(still, k * 0.01)
        assert not tilt.any() and not rate.any()
    f.update(still, 0.2)
    assert f.ready and np.allclose(f.update(still, 0.21)[1], 0)
    with pytest.raises(ValueError, match=r"expected \(2, 6\)"):
        f.update(np.zeros((2, 3)), 0.3)


def test_balance_config_checks():
    with pytest.raises(
        ValueError, match=r"^balance = 'gyro' is out of range: must be one of"
    ):
        controllers.make("table2", 1, balance="gyro")
    with pytest.raises(ValueError, match=r"balance_limit = 2.0 .* in \(0, 0.5\] rad"):
        controllers.make("open-loop", 1, balance="imu", balance_limit=2.0)
    ctl = controllers.make("table2", 1, balance="imu")
    ctl.reset()
    with pytest.raises(ValueError, match="needs the IMU samples"):
        ctl.step(np.zeros((1, 2)), 0.0)
    # balance = "none" is the paper's algorithm: the IMU changes nothing
    a, b = controllers.make("table2", 1), controllers.make("table2", 1)
    a.reset(), b.reset()
    for k in range(100):
        v = np.full((1, 2), 0.6 + 0.3 * (k > 50))
        np.testing.assert_array_equal(
            a.step(v, k * 0.01), b.step(v, k * 0.01, np.ones((1, 6)))
        )


def _tilted_imu(roll, pitch, rate=(0.0, 0.0)):
    acc = _rotation_about_x_then_y(np.array(roll), np.array(pitch))
    return np.concatenate([[rate[0], rate[1], 0.0], acc])[None]


def _correction(roll, pitch, rate=(0.0, 0.0)):
    bal = Balance(1, BalanceFields(balance="imu"))
    ctrl = np.zeros((1, len(robot.ACTUATOR_NAMES)))
    level = _tilted_imu(0.0, 0.0)
    for k in range(21):
        bal.correct(ctrl, level, k * 0.01, np.zeros(1))
    # the filter trusts the gyro at first: tilt it, then read the corrections
    out = ctrl
    for k in range(21, 400):
        out = bal.correct(ctrl, _tilted_imu(roll, pitch, rate), k * 0.01, np.zeros(1))
    return dict(zip(robot.ACTUATOR_NAMES, out[0], strict=True))


def _torso_tilt_after(delta: dict[str, float]) -> np.ndarray:
    """Torso (roll, pitch) [rad] change on the standing model when both legs'
    joints in `delta` move by their values: what each correction does."""
    m = scene.build_model()
    d = mujoco.MjData(m)
    base = controllers.make("table2", 1).reset()[0]
    out = []
    for dq in ({}, delta):
        mujoco.mj_resetDataKeyframe(m, d, m.key("stable").id)
        d.ctrl[:] = base
        for j, x in dq.items():
            for s in robot.SIDES:
                d.ctrl[m.actuator(f"{s}_{j}").id] += x
        for _ in range(600):
            mujoco.mj_step(m, d)
        R = d.xmat[m.body(robot.TORSO_BODY).id].reshape(3, 3)
        out.append([math.atan2(R[2, 1], R[2, 2]), math.asin(-R[2, 0])])
    return np.subtract(out[1], out[0])


@pytest.mark.parametrize(
    ("tilt", "joints", "axis"),
    [
        ((0.05, 0.0), ("ankle_roll", "hip_roll"), 0),
        ((-0.05, 0.0), ("ankle_roll", "hip_roll"), 0),
        ((0.0, 0.05), ("ankle_pitch",), 1),
        ((0.0, -0.05), ("ankle_pitch",), 1),
    ],
)
def test_each_correction_opposes_the_tilt(tilt, joints, axis):
    u = _correction(*tilt)
    for j in joints:
        for s in robot.SIDES:
            assert u[f"{s}_{j}"] != 0
        # the correction, applied on the standing model, tilts the torso back
        back = _torso_tilt_after({j: u[f"left_{j}"]})
        assert np.sign(back[axis]) == -np.sign(tilt[axis]), (j, back)
        assert abs(back[axis]) > 0.2 * abs(u[f"left_{j}"])
    others = {"ankle_pitch"} if axis == 0 else {"ankle_roll", "hip_roll"}
    for j in others:
        assert abs(u[f"left_{j}"]) < 1e-3


def test_rate_term_damps_and_the_limit_holds():
    u = _correction(0.0, 0.0, rate=(0.5, 0.0))
    assert u["left_ankle_roll"] > 0 and u["left_hip_roll"] > 0
    big = _correction(0.6, 0.0)
    assert big["left_ankle_roll"] == pytest.approx(BalanceFields().balance_limit)


def test_push_is_resisted_in_simulation():
    # a lateral push on the standing robot's torso: the layer keeps it nearer
    # upright than the gait alone (both read the same simulated IMU)
    from khr3hv import episode

    peaks = {}
    for bal in ("none", "imu"):
        roll = []

        def push(tick, roll=roll):
            xfrc = tick.batch.bind("xfrc_applied")
            xfrc[:, 1, 1] = 6.0 if 0.6 <= tick.t < 0.7 else 0.0
            R = tick.batch.bind("xmat")[0, 1].reshape(3, 3)
            roll.append(math.atan2(R[2, 1], R[2, 2]))

        cfg = episode.EpisodeConfig(
            controller="table2",
            controller_config={"balance": bal, "n_steps": 0, "settle_time": 0.3},
            adc=ADCConfig(),
            duration=1.5,
        )
        episode.run(cfg, [0], on_tick=push)
        peaks[bal] = np.abs(np.array(roll[50:]) - roll[50]).max()
    assert peaks["none"] > 0.01
    assert peaks["imu"] < 0.8 * peaks["none"], peaks


def test_waiting_integral_moves_a_held_body_and_leaks_away():
    cfg = BalanceFields(balance="imu")
    bal = Balance(2, cfg)
    ctrl = np.zeros((2, len(robot.ACTUATOR_NAMES)))
    level = np.tile(_tilted_imu(0.0, 0.0), (2, 1))
    for k in range(21):
        bal.correct(ctrl, level, k * 0.01, np.zeros(2), np.ones(2, bool))
    # a body held 2.6 deg off upright (a propped swing foot), sim 0 waiting
    held = np.tile(_tilted_imu(-0.045, 0.0), (2, 1))
    waiting = np.array([True, False])
    for k in range(21, 600):
        bal.correct(ctrl, held, k * 0.01, np.zeros(2), waiting)
    u = bal.correction[:, 1]  # ankle roll
    # both oppose the tilt; the waiting one keeps pushing past what the
    # proportional term gives, up to the limit
    assert u[1] < 0 and u[0] < u[1] - 0.02
    assert u[0] >= -cfg.balance_limit
    for k in range(600, 800):  # 2 s: 7 leak times
        bal.correct(ctrl, held, k * 0.01, np.zeros(2), np.zeros(2, bool))
    assert bal.correction[0, 1] == pytest.approx(bal.correction[1, 1], abs=1e-3)


def test_step_adapts_to_the_ground_the_feet_meet():
    c = BalanceFields(balance="imu")
    b = Balance(3, c)
    # unknown ground at the start: the careful step
    np.testing.assert_allclose(b.step_length(), c.rough_step_length)
    ids = np.arange(3)
    # sim 0 lands at one height every step (smooth), sim 1 on bumps of
    # +-4 mm, sim 2 on the smooth ground and then one bump
    heights = {0: [0.005] * 12, 1: [0.001, 0.009] * 6, 2: [0.005] * 11 + [0.0105]}
    for k in range(12):
        b.touchdown(ids, np.array([heights[i][k] for i in range(3)]))
        if k == 10:
            # calm: the decay took the start's estimate below calm_roughness
            assert b.step_length()[0] == pytest.approx(c.calm_step_length)
            assert b.step_length()[2] == pytest.approx(c.calm_step_length)
    s = b.step_length()
    assert s[0] == pytest.approx(c.calm_step_length)
    assert s[1] == pytest.approx(c.rough_step_length)  # 8 mm changes
    assert s[2] == pytest.approx(c.rough_step_length)  # one 5.5 mm bump
    assert b.roughness[2] == pytest.approx(0.0055)
    # between the two: linear in the estimate
    b.roughness[:] = 0.5 * (c.calm_roughness + c.rough_roughness)
    np.testing.assert_allclose(
        b.step_length(), 0.5 * (c.calm_step_length + c.rough_step_length)
    )
    with pytest.raises(ValueError, match="calm_roughness"):
        BalanceFields(calm_roughness=0.004, rough_roughness=0.003).check_balance()
    with pytest.raises(ValueError, match="roughness_decay"):
        BalanceFields(roughness_decay=1.0).check_balance()
    with pytest.raises(ValueError, match="calm_step_length"):
        BalanceFields(calm_step_length=0.07).check_balance()
