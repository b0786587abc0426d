"""The pure pieces of the standard inputs: frames, accelerations → forces, stamp pairing, the
measured-force controller path and the wheel model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu

from tv_common import topics
from tv_common.frames import quaternion_to_yaw, unwrap_angle, yaw_to_quaternion
from tv_controller.allocation import cg_forces
from tv_controller.controller import TorqueVectoringController
from tv_controller.measured import (
    ImuForces,
    StandardObserver,
    StandardSample,
    Unwrapper,
    sample_from_messages,
    yaw_acceleration,
)
from tv_controller.params import C_IZ, C_M, ControllerParams
from tv_controller.standard_controller import StandardInputController
from tv_controller.wheel_model import WheelModel
from tv_msgs.msg import DriverInput
from tv_sim.imu import cg_accelerations
from tv_sim.integrate import advance_nb
from tv_sim.vehicle import S_TACT, initial_state, tyre_forces_nb


# ----------------------------------------------------------------------------- frames
@pytest.mark.parametrize("yaw", [0.0, 0.3, -1.2, math.pi - 1e-9, -math.pi + 1e-9])
def test_yaw_quaternion_round_trip(yaw):
    q = yaw_to_quaternion(yaw)
    assert math.hypot(*q) == pytest.approx(1.0)
    assert q[:2] == (0.0, 0.0)
    assert quaternion_to_yaw(*q) == pytest.approx(yaw, abs=1e-15)
    assert quaternion_to_yaw(*(2.0 * v for v in q)) == pytest.approx(yaw, abs=1e-15)  # any norm


def test_unwrapping_follows_the_yaw_through_pi():
    yaws = np.linspace(0.0, 5.0 * math.pi, 400)  # 2.5 turns, 0.04 rad a sample
    unwrap = Unwrapper()
    out = [unwrap(*yaw_to_quaternion(y)) for y in yaws]
    np.testing.assert_allclose(out, yaws, atol=1e-12)
    assert unwrap_angle(None, 3.0) == 3.0
    assert unwrap_angle(3.1, -3.1) == pytest.approx(2.0 * math.pi - 3.1)


# ----------------------------------------------------------------------------- forces
def test_yaw_acceleration_schemes():
    r = lambda t: 0.2 + 0.5 * t - 3.0 * t * t  # noqa: E731 - quadratic yaw rate, r' = 0.5 - 6t
    t = (0.98, 0.99, 1.0)
    assert yaw_acceleration(tuple(map(r, t)), t) == pytest.approx(0.5 - 6.0, rel=1e-9)
    t_uneven = (0.97, 0.99, 1.0)
    assert yaw_acceleration(tuple(map(r, t_uneven)), t_uneven) == pytest.approx(-5.5, rel=1e-9)
    # two samples: the mean over the interval, the derivative half an interval earlier
    assert yaw_acceleration((r(0.99), r(1.0)), (0.99, 1.0)) == pytest.approx(
        0.5 - 6.0 * 0.995, rel=1e-9)


def test_imu_forces_newton_and_history():
    imu = ImuForces(1500.0, 2500.0)
    f = imu.update(0.0, 1.0, -2.0, 0.1)
    np.testing.assert_array_equal(f, [1500.0, -3000.0, 0.0])  # first sample: r' = 0
    f = imu.update(0.01, 0.0, 0.0, 0.12)  # second: backward difference
    assert f[2] == pytest.approx(2500.0 * 2.0)
    f = imu.update(0.02, 0.0, 0.0, 0.15)  # third: BDF2 (3*0.15 - 4*0.12 + 0.1) / 0.02
    assert f[2] == pytest.approx(2500.0 * (0.45 - 0.48 + 0.1) / 0.02)
    again = imu.update(0.02, 0.5, 0.0, 9.9)  # a repeated stamp: same r', new accelerations
    assert again[2] == f[2] and again[0] == 750.0
    assert imu.update(0.5, 0.0, 0.0, 0.0)[2] == 0.0  # a gap > max_gap: history restarts
    backward = ImuForces(1500.0, 2500.0, method="backward")
    for t, r in ((0.0, 0.1), (0.01, 0.12), (0.02, 0.15)):
        f = backward.update(t, 0.0, 0.0, r)
    assert f[2] == pytest.approx(2500.0 * 3.0)
    with pytest.raises(ValueError, match="yaw acceleration"):
        ImuForces(1500.0, 2500.0, method="central")


def test_imu_accelerations_are_the_tyre_forces_over_m(vp, carr):
    x = initial_state(25.0)
    x[1], x[3], x[S_TACT:S_TACT + 4] = 0.4, 0.3, (300.0, 100.0, 250.0, -50.0)
    fx, fy = np.empty(4), np.empty(4)
    tyre_forces_nb(x, 0.05, 0.6, vp.as_array(), fx, fy)
    a_x, a_y, a_z = cg_accelerations(fx, fy, 0.05, vp.as_array())
    expected = cg_forces(fx, fy, 0.05, carr)
    np.testing.assert_allclose([vp.m * a_x, vp.m * a_y], expected[:2], rtol=1e-14)
    assert a_z == vp.g


def test_sample_from_messages_reads_the_frames():
    odom, imu = Odometry(), Imu()
    tw = odom.twist.twist
    tw.linear.x, tw.linear.y, tw.angular.z = 20.0, 1.0, 0.2
    odom.pose.pose.position.x, odom.pose.pose.position.y = 5.0, -3.0
    imu.linear_acceleration.x, imu.linear_acceleration.y = 0.5, 4.0
    imu.angular_velocity.z = 0.21
    di = DriverInput(steering_angle=0.03, drive_torque=[1.0, 2.0, 3.0, 4.0])
    s = sample_from_messages(1.25, odom, imu, di, 0.7)
    assert (s.t, s.vx, s.vy, s.r, s.x, s.y, s.yaw) == (1.25, 20.0, 1.0, 0.2, 5.0, -3.0, 0.7)
    assert (s.a_x, s.a_y, s.gyro_z, s.delta) == (0.5, 4.0, 0.21, 0.03)
    assert s.sideslip == pytest.approx(math.atan2(1.0, 20.0))
    np.testing.assert_array_equal(s.tff, [1.0, 2.0, 3.0, 4.0])
    none = sample_from_messages(0.0, odom, imu, None, 0.0)
    assert none.delta == 0.0 and not none.tff.any()


# ----------------------------------------------------------------------------- pairing
def _stamped(msg: object, ns: int) -> object:
    msg.header.stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
    return msg


def test_stamp_buffer_exact_and_nearest():
    buf = topics.StampBuffer(keep=3)
    for ns in (10_000_000, 20_000_000, 30_000_000):
        buf.add(_stamped(Imu(), ns))
    assert topics.stamp_ns(buf.match(20_000_000).header.stamp) == 20_000_000
    assert buf.match(24_000_000) is None  # tolerance 0: exact only
    near = buf.match(24_000_000, 5_000_000)
    assert topics.stamp_ns(near.header.stamp) == 20_000_000
    tie = buf.match(25_000_000, 5_000_000)  # equally near 20 and 30 ms: the earlier
    assert topics.stamp_ns(tie.header.stamp) == 20_000_000
    assert buf.match(36_000_000, 5_000_000) is None
    for ns in range(40, 100, 10):
        buf.add(_stamped(Imu(), ns * 1_000_000))
    assert len(buf.by_ns) <= 6 and buf.match(10_000_000) is None  # the oldest are dropped
    assert topics.stamp_ns(buf.latest.header.stamp) == 90_000_000
    assert topics.step_of_stamp(1_230_000_000, 0.01) == 123
    assert topics.step_of_stamp(1_229_999_999, 0.01) == 123


def test_standard_pairing_waits_then_substitutes():
    pairing = topics.StandardPairing(tolerance_ns=5_000_000)
    ns = 100_000_000
    assert pairing.pair(ns) is None  # nothing yet: keep waiting
    assert pairing.pair(ns, force=True) == (None, None)  # nothing at all (2 substitutions)
    pairing.imu.add(_stamped(Imu(), ns))
    assert pairing.pair(ns) is None  # the driver input is missing
    pairing.driver.add(_stamped(DriverInput(step=7), ns - 3_000_000))
    imu, di = pairing.pair(ns, force=True)  # the nearest within the tolerance
    assert di.step == 7 and pairing.substitutions == 2
    pairing.driver.add(_stamped(DriverInput(step=8), ns))
    assert pairing.pair(ns)[1].step == 8  # exact: at once
    imu, di = pairing.pair(ns + 50_000_000, force=True)  # none within: the latest, counted
    assert di.step == 8 and pairing.substitutions == 4  # both inputs


def test_standard_message_validation():
    odom = Odometry(child_frame_id="base_link")
    odom.pose.pose.orientation.w = 1.0
    topics.validate_odometry(odom)
    with pytest.raises(topics.InvalidMessage, match="child_frame_id"):
        topics.validate_odometry(Odometry(child_frame_id="base_footprint"))
    topics.validate_odometry(Odometry(child_frame_id="x", pose=odom.pose), base_frame="")
    odom.twist.twist.linear.y = math.nan
    with pytest.raises(topics.InvalidMessage, match="twist.twist.linear.y"):
        topics.validate_odometry(odom)
    zero = Odometry(child_frame_id="base_link")
    zero.pose.pose.orientation.w = 0.0
    with pytest.raises(topics.InvalidMessage, match="quaternion"):
        topics.validate_odometry(zero)
    imu = Imu()
    imu.header.frame_id = "base_link"
    topics.validate_imu(imu)
    imu.angular_velocity.z = math.inf
    with pytest.raises(topics.InvalidMessage, match="angular_velocity.z"):
        topics.validate_imu(imu)
    assert topics.TOPIC_TYPES[topics.ODOM] == "nav_msgs/msg/Odometry"
    assert topics.input_qos(topics.IMU, "sensor_data").depth == 5


# ----------------------------------------------------------------------------- controller path
def _inputs(vp):
    x = initial_state(25.0)
    x[1], x[3], x[S_TACT:S_TACT + 4] = 0.3, 0.25, (400.0, 100.0, 350.0, 80.0)
    fx, fy = np.empty(4), np.empty(4)
    tyre_forces_nb(x, 0.04, 0.5, vp.as_array(), fx, fy)
    return x, fx, fy


def test_measured_path_equals_the_tyre_force_path(vp, carr):
    """Given the C.G. forces of the tyres, T_act and f_x, step_measured is step, bit for bit,
    over a run of steps (correction and estimate carried)."""
    for preset in (ControllerParams(), ControllerParams(cim="envelope")):
        a, b = TorqueVectoringController(vp, preset), TorqueVectoringController(vp, preset)
        x, fx, fy = _inputs(vp)
        tff = np.array([150.0, 150.0, 150.0, 150.0])
        for k in range(30):
            fy_k = fy * (1.0 + 0.01 * k)
            ref = a.step(0.04, tff, 25.0, 0.3, 0.25, fx, fy_k, x[S_TACT:S_TACT + 4])
            act = cg_forces(fx, fy_k, 0.04, a.c)
            out = b.step_measured(0.04, tff, 25.0, 0.3, 0.25, act, x[S_TACT:S_TACT + 4], fx)
            for field in ("torque", "correction", "desired", "actual", "error"):
                np.testing.assert_array_equal(getattr(out, field), getattr(ref, field))
            assert out.P == ref.P and out.mu_hat == ref.mu_hat


def test_measured_path_without_wheel_forces(vp, carr):
    """fx None: anti-windup off (as the tyre-force path with antiwindup false); t_act None: the
    controller's own last command."""
    x, fx, fy = _inputs(vp)
    tff = np.full(4, 600.0)  # large: saturates, so the anti-windup would act
    noaw = TorqueVectoringController(vp, ControllerParams(antiwindup=False))
    meas = TorqueVectoringController(vp)
    act = cg_forces(fx, fy, 0.04, meas.c)
    for _ in range(5):
        ref = noaw.step(0.04, tff, 25.0, 0.3, 0.25, fx, fy, meas.last_command.copy())
        out = meas.step_measured(0.04, tff, 25.0, 0.3, 0.25, act)
        np.testing.assert_array_equal(out.torque, ref.torque)
        np.testing.assert_array_equal(meas.last_command, out.torque)
    meas.reset()
    assert not meas.last_command.any()


def test_motor_model_tracks_the_plant(vp, carr):
    wheels = WheelModel(vp, carr, 0.01)
    x = initial_state(20.0)
    p = vp.as_array()
    rng = np.random.default_rng(1)
    for _ in range(100):
        cmd = rng.uniform(-1200.0, 1200.0, 4)  # beyond T_max: clipped as the plant does
        advance_nb(x, 0.0, cmd, 1.0, p, 0.001, 10)
        wheels.command(cmd)
        np.testing.assert_allclose(wheels.t_act, x[S_TACT:S_TACT + 4], rtol=1e-7, atol=1e-4)  # RK4


def test_wheel_model_finds_friction_and_wheel_forces(vp, carr):
    """Cornering (excited): μ̂_w = μ and f̂_x = the plant's f_x, saturated wheels included;
    excited but measured with the opposite sign (no μ explains it): μ̂_w holds; straight ahead
    (not excited): μ̂_w drifts back towards μ_nom."""
    p = vp.as_array()
    for mu in (0.3, 0.5, 0.8):
        x = initial_state(25.0)
        x[1], x[3], x[S_TACT:S_TACT + 4] = -0.3, 0.3, (900.0, 50.0, 800.0, 100.0)
        fx, fy = np.empty(4), np.empty(4)
        tyre_forces_nb(x, 0.05, mu, p, fx, fy)
        fy_meas = cg_forces(fx, fy, 0.05, carr)[1]
        wheels = WheelModel(vp, carr, 0.01)
        wheels.t_act = x[S_TACT:S_TACT + 4].copy()
        est = wheels.wheel_forces(25.0, -0.3, 0.3, 0.05, fy_meas)
        assert wheels.mu == pytest.approx(mu, abs=1e-9)
        np.testing.assert_allclose(est, fx, rtol=1e-9)
        assert np.abs(fx).max() < 900.0 / vp.r_eff  # a wheel is saturated
    before = wheels.mu
    wheels.wheel_forces(25.0, -0.3, 0.3, 0.05, -fy_meas)
    assert wheels.mu == before
    wheels.wheel_forces(25.0, 0.0, 0.0, 0.0, 0.0)
    assert before < wheels.mu < 1.0


def test_standard_controller_on_exact_signals(vp):
    """StandardInputController runs: forces m a, I_z r'; its wheel model then follows the
    commands (T̂_act = the plant's motor lag)."""
    ctl = StandardInputController(vp)
    assert ctl.c[C_M] == vp.m and ctl.c[C_IZ] == vp.iz
    out = None
    for k in range(3):
        s = StandardSample(t=0.01 * k, vx=25.0, vy=0.0, yaw=0.0, r=0.01 * k, x=0.0, y=0.0,
                           a_x=0.1, a_y=0.2, gyro_z=0.01 * k, delta=0.0, tff=np.full(4, 100.0))
        out = ctl.step(s)
    np.testing.assert_allclose(out.actual, [0.1 * vp.m, 0.2 * vp.m, vp.iz * 1.0])
    assert ctl.wheels.t_act.any()
    ctl.reset()
    assert not ctl.wheels.t_act.any() and ctl.imu.times == []
    literal = StandardInputController(vp, wheel_model=False)
    assert literal.wheels is None
    out = literal.step(s)  # T_act = the last command, no anti-windup
    np.testing.assert_array_equal(literal.core.last_command, out.torque)


def test_observer_error_is_the_controllers_with_the_paper_cim(vp):
    """With the paper CIM (which reads neither μ̂ nor T_act) the tuner's observation error on
    standard inputs equals the controller's error of the same step."""
    ctl = StandardInputController(vp)
    obs = StandardObserver(ctl.c)
    for k in range(5):
        s = StandardSample(t=0.01 * k, vx=25.0, vy=0.1 * k, yaw=0.01 * k, r=0.05 * k, x=k,
                           y=0.0, a_x=0.3, a_y=1.0 * k, gyro_z=0.05 * k, delta=0.02 * k,
                           tff=np.full(4, 150.0))
        o = obs.step(s)
        out = ctl.step(s)
        np.testing.assert_allclose(o[:3], out.error, rtol=1e-12, atol=1e-9)
        np.testing.assert_array_equal(o[3:], [s.vx, s.vy, s.yaw, s.r, s.x, s.y])
