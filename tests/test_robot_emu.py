"""The emulated robot: firmware C code in the loop with the motor and kinematics models."""
from __future__ import annotations

import math

import pytest

from fieldnav.services.radio.packet import encode_frame
from fieldnav.core.geometry import wrap_angle
from fieldnav.services.robot_emu.firmware import TICK_MS, Firmware, default_config
from fieldnav.services.robot_emu.kinematics import body_velocity, integrate_arc
from fieldnav.services.robot_emu.motor import MotorParams, WheelDrive
from fieldnav.services.robot_emu.noisy_link import NoisyLink
from fieldnav.services.robot_emu.robot import TICK_S, EmulatedRobot, RobotParams

COMMAND_PERIOD_TICKS = 10      # the planner sends at 10 Hz (thesis 3.3: 100 ms sampling)


def drive(robot: EmulatedRobot, vl: float, vr: float, seconds: float, ctrl: str = "drive"):
    """Command (vl, vr) every 100 ms for `seconds`; returns the true left/right speeds per tick."""
    speeds = []
    for k in range(round(seconds / TICK_S)):
        if k % COMMAND_PERIOD_TICKS == 0:
            robot.feed(encode_frame([(robot.robot_id, vl, vr, ctrl)], seq=k // COMMAND_PERIOD_TICKS))
        robot.step(TICK_S)
        speeds.append((robot.true_vl_mm_s, robot.true_vr_mm_s))
    return speeds


def step_figures(speeds, target):
    t90 = next((i + 1) * TICK_S for i, v in enumerate(speeds) if v >= 0.9 * target)
    overshoot = max(speeds) / target - 1.0
    final = sum(speeds[-30:]) / 30
    return t90, overshoot, final


def test_step_response_100_mm_s_meets_spec():
    robot = EmulatedRobot(1)
    speeds = drive(robot, 100, 100, 1.0)
    for side, series in (("left", [s[0] for s in speeds]), ("right", [s[1] for s in speeds])):
        t90, overshoot, final = step_figures(series, 100.0)
        print(f"\n100 mm/s step, {side}: 90 % at {t90:.2f} s, overshoot {overshoot * 100:.1f} %, "
              f"mean of last 0.3 s {final:.1f} mm/s")
        assert t90 <= 0.3
        assert overshoot < 0.10
        assert final == pytest.approx(100.0, abs=3.0)


@pytest.mark.parametrize("target", [-100.0, 40.0, 300.0])
def test_step_response_other_speeds(target):
    robot = EmulatedRobot(1)
    speeds = [s[0] for s in drive(robot, target, target, 1.0)]
    sign = math.copysign(1.0, target)
    t90, overshoot, final = step_figures([sign * v for v in speeds], abs(target))
    print(f"\n{target:.0f} mm/s step: 90 % at {t90:.2f} s, overshoot {overshoot * 100:.1f} %")
    assert t90 <= 0.3
    assert sign * final == pytest.approx(target, abs=0.04 * abs(target) + 2.0)


def test_integral_action_is_what_overcomes_friction():
    # thesis 2.4.5: "integrator action is required to overcome the friction"
    p_only = EmulatedRobot(1, params=RobotParams(ki_pct_per_mm=0.0))
    with_i = EmulatedRobot(1)
    p_final = sum(s[0] for s in drive(p_only, 30, 30, 1.0)[-30:]) / 30
    pi_final = sum(s[0] for s in drive(with_i, 30, 30, 1.0)[-30:]) / 30
    print(f"\n30 mm/s reference: P only settles at {p_final:.1f} mm/s, PI at {pi_final:.1f} mm/s")
    assert p_final < 5.0            # P alone cannot even break away from static friction
    assert pi_final == pytest.approx(30.0, abs=3.0)


def test_static_friction_holds_a_wheel_at_rest():
    params = MotorParams()
    wheel = WheelDrive(params, 2.5e-4, TICK_S)
    breakaway_pct = params.static_nm / (params.gear_ratio * params.torque_constant_nm_per_a
                                        / params.armature_resistance_ohm * params.supply_v / 100)
    for _ in range(100):
        wheel.advance(0.95 * breakaway_pct)
    assert wheel.speed_rad_s == 0.0 and wheel.angle_rad == 0.0
    wheel.advance(1.05 * breakaway_pct)
    assert wheel.speed_rad_s > 0.0


def _fine_euler(params, load, duty, w0, seconds, dt=1e-6):
    probe = WheelDrive(params, load, dt)
    inertia = probe.time_constant_s * probe._damping
    w, angle = w0, 0.0
    drive_torque = probe._gain * duty * probe._volts_per_pct
    for _ in range(round(seconds / dt)):
        if w == 0.0:
            if abs(drive_torque) <= params.static_nm:
                continue
            friction = math.copysign(params.coulomb_nm, drive_torque)
        else:
            friction = math.copysign(params.coulomb_nm, w)
        w_next = w + dt * (drive_torque - probe._damping * w - friction) / inertia
        if w != 0.0 and w_next * w < 0.0:
            w_next = 0.0
        angle += 0.5 * (w + w_next) * dt
        w = w_next
    return w, angle


@pytest.mark.parametrize("duty, w0", [(30.0, 0.0), (30.0, 20.0), (-20.0, 5.0), (2.0, 3.0), (0.0, -4.0)])
def test_closed_form_tick_matches_fine_integration(duty, w0):
    params, load = MotorParams(), 2.5e-4
    wheel = WheelDrive(params, load, TICK_S)
    wheel.speed_rad_s = w0
    turn = wheel.advance(duty)
    w_ref, angle_ref = _fine_euler(params, load, duty, w0, TICK_S)
    assert wheel.speed_rad_s == pytest.approx(w_ref, abs=2e-3)
    assert turn == pytest.approx(angle_ref, abs=2e-5)


def test_kinematics_thesis_2_3_1():
    assert body_velocity(100.0, 200.0, 110.0) == pytest.approx((150.0, 100.0 / 110.0))
    x, y, th = integrate_arc(0.0, 0.0, 0.0, 50.0, 50.0, 110.0)
    assert (x, y, th) == pytest.approx((50.0, 0.0, 0.0))
    x, y, th = integrate_arc(10.0, 20.0, 0.3, -20.0, 20.0, 110.0)      # turn on the spot
    assert (x, y) == pytest.approx((10.0, 20.0)) and th == pytest.approx(0.3 + 40.0 / 110.0)
    # A quarter circle of radius R = (L/2)(s_R + s_L)/(s_R − s_L), in one step or many.
    radius, base = 200.0, 110.0
    arc = math.pi / 2 * radius
    s_l, s_r = arc * (radius - base / 2) / radius, arc * (radius + base / 2) / radius
    pose = (0.0, 0.0, 0.0)
    for _ in range(7):
        pose = integrate_arc(*pose, s_l / 7, s_r / 7, base)
    assert pose == pytest.approx((radius, radius, math.pi / 2))
    assert integrate_arc(0.0, 0.0, 0.0, s_l, s_r, base) == pytest.approx((radius, radius, math.pi / 2))
    assert wrap_angle(3 * math.pi) == pytest.approx(math.pi)


def test_robot_drives_a_circle_and_heading_follows_the_wheels():
    robot = EmulatedRobot(3, x_mm=0.0, y_mm=0.0, theta_rad=0.0)
    drive(robot, 60, 100, 3.0)
    v, omega = body_velocity(60, 100, robot.params.wheel_base_mm)
    assert robot.theta_rad > 0 and robot.y_mm > 0                  # turned left (CCW)
    # After the start-up transient the heading advances at ω = (V_R − V_L)/L.
    theta0, t0 = robot.theta_rad, robot.time_s
    drive(robot, 60, 100, 1.0)
    rate = wrap_angle(robot.theta_rad - theta0) / (robot.time_s - t0)
    assert rate == pytest.approx(omega, rel=0.05)


def test_failsafe_stops_the_robot_after_the_last_command():
    robot = EmulatedRobot(1)
    robot.feed(encode_frame([(1, 100, 100, "drive")], seq=0))
    robot.step(0.2)
    assert not robot.failsafe and robot.ref_vl_mm_s == 100.0
    robot.step(0.1)                                                 # 300 ms since the command
    assert robot.failsafe and robot.ref_vl_mm_s == 0.0
    x_at_failsafe = robot.x_mm
    robot.step(1.0)
    assert robot.true_vl_mm_s == 0.0 and robot.true_vr_mm_s == 0.0
    assert robot.x_mm - x_at_failsafe < 15.0
    assert 10.0 < robot.x_mm < 30.0       # ~100 mm/s for ~0.25 s, minus the start-up
    assert robot.running


def test_frames_for_other_robots_do_not_keep_it_alive():
    robot = EmulatedRobot(1)
    robot.feed(encode_frame([(1, 100, 100, "drive")], seq=0))
    for k in range(1, 30):
        robot.step(TICK_S * COMMAND_PERIOD_TICKS / 2)
        robot.feed(encode_frame([(2, 100, 100, "drive")], seq=k))
    assert robot.failsafe
    assert robot.counters()["no_entry_for_me"] == 29


def test_stop_and_exit_control_bytes():
    robot = EmulatedRobot(1)
    drive(robot, 100, 100, 0.5)
    drive(robot, 100, 100, 0.5, ctrl="stop")
    assert robot.true_vl_mm_s == 0.0 and robot.running and not robot.failsafe
    drive(robot, 80, 80, 0.5)
    assert robot.true_vl_mm_s > 50.0
    robot.feed(encode_frame([(1, 80, 80, "exit")], seq=1))
    robot.step(0.5)
    assert robot.running and robot.ref_vl_mm_s == 0.0            # one exit frame only holds the wheels
    robot.feed(encode_frame([(1, 80, 80, "exit")], seq=2) + encode_frame([(1, 80, 80, "exit")], seq=3))
    robot.step(0.5)
    assert not robot.running and robot.duty_pct == (0, 0) and robot.true_vl_mm_s == 0.0
    x = robot.x_mm
    drive(robot, 80, 80, 0.5)                                      # the program has ended
    assert robot.x_mm == x


def test_several_robots_in_one_process_are_independent():
    a, b = EmulatedRobot(1, 0.0, 0.0, 0.0), EmulatedRobot(2, 0.0, 500.0, math.pi)
    for k in range(50):
        if k % 10 == 0:
            frame = encode_frame([(1, 100, 100, "drive"), (2, -50, 50, "drive")], seq=k)
            a.feed(frame)
            b.feed(frame)
        a.step(TICK_S)
        b.step(TICK_S)
    assert a.ref_vl_mm_s == 100.0 and b.ref_vl_mm_s == -50.0 and b.ref_vr_mm_s == 50.0
    assert a.x_mm > 20.0 and abs(a.theta_rad) < 1e-9
    assert abs(b.x_mm) < 1.0 and b.y_mm == pytest.approx(500.0, abs=1.0)
    assert wrap_angle(b.theta_rad - math.pi) > 0.3                 # spun CCW on the spot


def test_step_keeps_the_remainder():
    robot = EmulatedRobot(1)
    assert robot.step(0.015) == 1 and robot.time_s == pytest.approx(0.01)
    assert robot.step(0.015) == 2 and robot.time_s == pytest.approx(0.03)
    assert sum(robot.step(0.001) for _ in range(1000)) == 100
    assert robot.time_s == pytest.approx(1.03)
    with pytest.raises(ValueError, match="dt_s"):
        robot.step(-1.0)


def test_firmware_defaults_agree_with_robot_params():
    config, params = default_config(), RobotParams()
    assert config["cmd_timeout_ms"] == params.cmd_timeout_ms
    assert config["kp_pct_per_mm_s"] == pytest.approx(params.kp_pct_per_mm_s)
    assert config["ki_pct_per_mm"] == pytest.approx(params.ki_pct_per_mm)
    assert config["mm_per_count"] == pytest.approx(params.mm_per_count)


def test_configurable_timeout_reaches_the_firmware():
    robot = EmulatedRobot(1, params=RobotParams(cmd_timeout_ms=100))
    robot.feed(encode_frame([(1, 50, 50, "drive")], seq=0))
    robot.step(0.09)
    assert not robot.failsafe
    robot.step(0.02)
    assert robot.failsafe


def test_bad_parameters_named():
    with pytest.raises(ValueError, match="wheel_base_mm"):
        RobotParams(wheel_base_mm=0)
    with pytest.raises(ValueError, match="coulomb_nm"):
        MotorParams(coulomb_nm=0.1, static_nm=0.05)
    with pytest.raises(ValueError, match="addr"):
        Firmware(300)


def test_noisy_link_is_deterministic_and_impairs_at_the_given_rates():
    data = bytes(range(256)) * 4
    a, b = NoisyLink(1e-2, 2e-2, 0.0, seed=5), NoisyLink(1e-2, 2e-2, 0.0, seed=5)
    out_a = [a.apply(data) for _ in range(20)]
    assert out_a == [b.apply(data) for _ in range(20)]
    assert out_a != [NoisyLink(1e-2, 2e-2, 0.0, seed=6).apply(data) for _ in range(20)]
    assert a.bits_flipped / (20 * len(data) * 8) == pytest.approx(1e-2, rel=0.15)
    assert a.bytes_dropped / (20 * len(data)) == pytest.approx(2e-2, rel=0.15)
    assert NoisyLink(seed=1).apply(data) == data
    truncating = NoisyLink(truncate_rate=1.0, seed=1)
    assert all(len(truncating.apply(data)) < len(data) for _ in range(10))
    with pytest.raises(ValueError, match="drop_rate"):
        NoisyLink(drop_rate=1.5)


def test_emulated_robot_over_a_noisy_link_still_drives():
    robot, link = EmulatedRobot(1), NoisyLink(bit_flip_rate=1e-3, drop_rate=1e-3, seed=2)
    for k in range(200):
        if k % COMMAND_PERIOD_TICKS == 0:
            robot.feed(link.apply(encode_frame([(1, 100, 100, "drive")], seq=k // 10)))
        robot.step(TICK_S)
    assert robot.x_mm == pytest.approx(190.0, abs=20.0)
    assert robot.counters()["frames_ok"] >= 15


# --- Pinned to documented values, not to the emulator's own parameters --------------------

DOCUMENTED_WHEEL_BASE_MM = 110.0        # L, thesis 2.3.1 (the robot the controller is tuned for)
DOCUMENTED_CMD_TIMEOUT_MS = 250         # FW_CMD_TIMEOUT_MS, firmware/PROTOCOL.md


def test_turn_rate_is_that_of_the_documented_wheel_base():
    """Spinning on the spot at ±50 mm/s turns at (V_R − V_L)/L with L = 110 mm, over 1 s of emulation."""
    robot = EmulatedRobot(1, x_mm=0.0, y_mm=0.0, theta_rad=0.0)
    drive(robot, -50, 50, 0.5)                                     # past the start-up transient
    theta0, t0 = robot.theta_rad, robot.time_s
    drive(robot, -50, 50, 1.0)
    rate = wrap_angle(robot.theta_rad - theta0) / (robot.time_s - t0)
    assert rate == pytest.approx(100.0 / DOCUMENTED_WHEEL_BASE_MM, rel=0.05)
    assert math.hypot(robot.x_mm, robot.y_mm) < 1.0                # on the spot


def test_controller_and_emulator_agree_on_the_wheel_base():
    from fieldnav.services.planner.params import load_params
    assert load_params().wheel_base_mm == RobotParams().wheel_base_mm == DOCUMENTED_WHEEL_BASE_MM


def _failsafe_trip_ms(firmware: Firmware, command_at_ms: int) -> int:
    """Feed one command at command_at_ms on the simulated clock, run 10 ms ticks; ms until the failsafe."""
    firmware.set_clock_ms(command_at_ms)
    firmware.rx(encode_frame([(firmware.addr, 100, 100, "drive")], seq=command_at_ms // 10 % 256))
    for clock_ms in range(command_at_ms + TICK_MS, command_at_ms + 2000, TICK_MS):
        firmware.tick(clock_ms, 0, 0)
        if firmware.failsafe:
            assert firmware.ref_mm_s() == (0.0, 0.0)
            return clock_ms - command_at_ms
        assert firmware.ref_mm_s() == (100.0, 100.0)
    raise AssertionError("the failsafe never tripped")


@pytest.mark.parametrize("make", [lambda: Firmware(1), lambda: EmulatedRobot(1).firmware],
                         ids=["firmware-default", "emulator-default"])
def test_failsafe_trips_250_to_300_ms_after_the_last_command(make):
    """On the simulated clock, through the C firmware: not before 250 ms of silence, and by the
    tick after it (10 ms ticks; 300 ms allows for a late tick), again after a fresh command."""
    firmware = make()
    assert DOCUMENTED_CMD_TIMEOUT_MS <= _failsafe_trip_ms(firmware, 0) <= 300
    assert DOCUMENTED_CMD_TIMEOUT_MS <= _failsafe_trip_ms(firmware, 5000) <= 300


def _python_model(robot_id: int, x_mm: float, y_mm: float, theta_rad: float, params: RobotParams):
    """The tick as motor.py, kinematics.py and the firmware's Python face compute it: the
    reference plant.c must match to the bit."""
    firmware = Firmware(robot_id, params.cmd_timeout_ms, kp_pct_per_mm_s=params.kp_pct_per_mm_s,
                        ki_pct_per_mm=params.ki_pct_per_mm, mm_per_count=params.mm_per_count)
    load = 0.5 * params.mass_kg * (params.wheel_radius_mm / 1000.0) ** 2
    left, right = WheelDrive(params.motor, load, TICK_S), WheelDrive(params.motor, load, TICK_S)
    per_rad = params.encoder_counts_per_rev / (2.0 * math.pi)
    state = {"pose": (x_mm, y_mm, theta_rad), "ticks": 0}

    def tick():
        duties = firmware.tick(state["ticks"] * TICK_MS, math.floor(left.angle_rad * per_rad),
                               math.floor(right.angle_rad * per_rad))
        left_mm = left.advance(duties[0]) * params.wheel_radius_mm
        right_mm = right.advance(duties[1]) * params.wheel_radius_mm
        if left_mm or right_mm:
            state["pose"] = integrate_arc(*state["pose"], left_mm, right_mm, params.wheel_base_mm)
        state["ticks"] += 1
        return (*state["pose"], left.speed_rad_s * params.wheel_radius_mm, right.speed_rad_s * params.wheel_radius_mm,
                duties, firmware.measured_mm_s())

    return firmware, tick


def test_the_c_tick_is_the_python_model_to_the_bit():
    """Random speeds, reversals, stops and silences (the failsafe) over 40 s of two robot
    designs: pose, true and measured wheel speeds and duties equal at every tick."""
    import random

    rng = random.Random(9)
    for params in (RobotParams(), RobotParams(wheel_radius_mm=20.0, mass_kg=1.4, encoder_counts_per_rev=1024,
                                              motor=MotorParams(coulomb_nm=0.03, static_nm=0.05))):
        robot = EmulatedRobot(3, -100.0, 250.0, 3.0, params)
        firmware, tick = _python_model(3, -100.0, 250.0, 3.0, params)
        vl = vr = 0.0
        for k in range(4000):
            if k % 10 == 0 and rng.random() < 0.9:
                if rng.random() < 0.2:
                    vl, vr = rng.choice(((0.0, 0.0), (-vl, -vr), (vr, vl)))
                else:
                    vl, vr = rng.uniform(-300, 300), rng.uniform(-300, 300)
                frame = encode_frame([(3, vl, vr, "stop" if rng.random() < 0.05 else "drive")], seq=k // 10)
                robot.feed(frame)
                firmware.set_clock_ms(k * TICK_MS)
                firmware.rx(frame)
            robot.tick()
            x, y, theta, true_vl, true_vr, duties, measured = tick()
            assert (robot.x_mm, robot.y_mm, robot.theta_rad) == (x, y, theta), k
            assert (robot.true_vl_mm_s, robot.true_vr_mm_s) == (true_vl, true_vr), k
            assert robot.duty_pct == duties and robot.measured_wheels_mm_s() == measured, k
        assert robot.time_s == 4000 * TICK_S
