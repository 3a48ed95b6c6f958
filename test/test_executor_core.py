"""Unit and property tests of the execution core (no rclpy).

Covers ``energy_buffer`` (buffer, delivered bits), ``executor_schedule`` (slot/phase logic,
validation, the slot executor), ``kinematics`` (plan following, speed limit, wind) and
``frames`` (ENU <-> NED).  Hypothesis runs derandomised (seeded) with few examples.
"""

import math

from hypothesis import given, seed, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from uavbc_ros.core.config import load_config
from uavbc_ros.core.execution.energy_buffer import BufferParams, DeliveredBits, EnergyBuffer
from uavbc_ros.core.execution.executor_schedule import (Mode, phase_at, Schedule, ScheduleError,
                                                        segments, SlotExecutor, validate_schedule)
from uavbc_ros.core.execution.frames import (enu_to_ned, ned_to_enu, quaternion_xyzw_to_yaw,
                                             yaw_enu_to_ned, yaw_ned_to_enu,
                                             yaw_to_quaternion_xyzw)
from uavbc_ros.core.model import (downlink_rate_bps, downlink_snr, EULER_GAMMA, harvest_power_w,
                                  Scenario, uplink_rate_bps)
from uavbc_ros.core.model.channel import sample_channel
from uavbc_ros.core.model.kinematics import (KinematicVehicle, limit_speed, reference_at,
                                             TimedPath, tracking_velocity, VehicleParams)

PROPERTY = settings(max_examples=60, deadline=None, derandomize=True)


# --- energy buffer -------------------------------------------------------------------------
def test_buffer_params_rejected_with_reason():
    with pytest.raises(ValueError, match='buffer.capacity_j'):
        BufferParams(0.0, 0.0, 1e-6)
    with pytest.raises(ValueError, match='initial_energy_j'):
        BufferParams(1.0, 2.0, 1e-6)
    with pytest.raises(ValueError, match='circuit_power_w'):
        BufferParams(1.0, 0.5, -1.0)
    with pytest.raises(ValueError, match='finite'):
        BufferParams(float('nan'), 0.0, 0.0)


def test_buffer_harvest_clips_at_capacity_and_counts_spill():
    buf = EnergyBuffer(BufferParams(1.0, 0.9, 1e-6))
    stored = buf.harvest(2.0, 0.1)
    assert stored == pytest.approx(0.1)
    assert buf.energy_j == pytest.approx(1.0)
    assert buf.spilled_j == pytest.approx(0.1)
    assert buf.harvest(1.0, float('nan')) == 0.0
    assert buf.harvest(1.0, -5.0) == 0.0


def test_buffer_shortens_backscatter_it_cannot_pay_for():
    buf = EnergyBuffer(BufferParams(1.0, 2e-7, 1e-6))
    granted = buf.backscatter(0.5)
    assert granted == pytest.approx(0.2)
    assert buf.energy_j == 0.0
    assert buf.backscatter(1.0) == 0.0
    free = EnergyBuffer(BufferParams(1.0, 0.0, 0.0))
    assert free.backscatter(3.0) == 3.0


@seed(4)
@PROPERTY
@given(st.lists(st.tuples(st.booleans(), st.floats(0.0, 2.0), st.floats(0.0, 1e-4)),
                min_size=1, max_size=40),
       st.floats(1e-6, 1e-3), st.floats(0.0, 1.0), st.floats(0.0, 1e-4))
def test_buffer_stays_within_bounds_and_conserves_energy(ops, capacity_j, fill, pc_w):
    buf = EnergyBuffer(BufferParams(capacity_j, fill * capacity_j, pc_w))
    for is_harvest, duration_s, power_w in ops:
        if is_harvest:
            buf.harvest(duration_s, power_w)
        else:
            granted = buf.backscatter(duration_s)
            assert 0.0 <= granted <= duration_s
        assert 0.0 <= buf.energy_j <= capacity_j
    balance = fill * capacity_j + buf.harvested_j - buf.consumed_j
    assert buf.energy_j == pytest.approx(balance, abs=1e-15)


def test_delivered_bits_pending_head_is_credited_at_first_rate():
    bits = DeliveredBits()
    assert bits.add(0.1, 0.0) == 0.0
    assert bits.add(0.2, 1000.0) == pytest.approx(300.0)
    bits.end_run()
    bits.add(0.5, 0.0)
    bits.end_run()
    assert bits.add(0.1, 10.0) == pytest.approx(1.0)
    assert bits.bits == pytest.approx(301.0)
    assert bits.backscatter_s == pytest.approx(0.9)


# --- schedule ------------------------------------------------------------------------------
def _schedule(tau, eta=None, start=10.0, slot=0.5, plan_id=0):
    tau = np.asarray(tau, dtype=float)
    eta = np.full_like(tau, 0.5) if eta is None else np.asarray(eta, dtype=float)
    return Schedule(start, slot, plan_id, tau, eta)


def test_phase_at_harvest_then_backscatter_and_safe_outside():
    sc = _schedule([0.2, 1.0, 0.0], eta=[0.1, 0.2, 0.3])
    assert phase_at(sc, 9.0).mode == Mode.HARVEST and phase_at(sc, 9.0).slot == -1
    p = phase_at(sc, 10.0)
    assert (p.slot, p.mode) == (0, Mode.HARVEST) and p.end_s == pytest.approx(10.4)
    p = phase_at(sc, 10.45)
    assert (p.slot, p.mode, p.eta) == (0, Mode.BACKSCATTER, 0.1)
    assert phase_at(sc, 10.5).mode == Mode.BACKSCATTER and phase_at(sc, 10.5).slot == 1
    assert phase_at(sc, 11.2).mode == Mode.HARVEST and phase_at(sc, 11.2).slot == 2
    after = phase_at(sc, 11.5)
    assert (after.slot, after.mode) == (3, Mode.HARVEST)
    assert phase_at(None, 0.0).mode == Mode.HARVEST


@seed(5)
@PROPERTY
@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=12), st.floats(-2.0, 8.0),
       st.floats(0.0, 8.0))
def test_segments_cover_interval_and_match_phase_at(tau, t0_offset, length):
    sc = _schedule(tau, start=0.0, slot=0.5)
    t0, t1 = t0_offset, t0_offset + length
    pieces = segments(sc, t0, t1)
    assert sum(p.duration_s for p in pieces) == pytest.approx(max(0.0, t1 - t0), abs=1e-9)
    for a, b in zip(pieces, pieces[1:]):
        assert b.start_s == pytest.approx(a.end_s, abs=1e-12)
    for p in pieces:
        mid = 0.5 * (p.start_s + p.end_s)
        ref = phase_at(sc, mid)
        assert (ref.slot, ref.mode) == (p.slot, p.mode)
    inside = segments(sc, -1.0, sc.end_time_s + 1.0)
    scheduled = sum(p.duration_s for p in inside if p.mode == Mode.BACKSCATTER)
    assert scheduled == pytest.approx(0.5 * sum(tau), abs=1e-9)


@pytest.mark.parametrize('tau, eta, expected, match', [
    ([0.5, float('nan')], [0.1, 0.1], None, 'tau\\[1\\] is not finite'),
    ([0.5, 1.2], [0.1, 0.1], None, 'outside \\[0, 1\\]'),
    ([0.5, -0.1], [0.1, 0.1], None, 'outside \\[0, 1\\]'),
    ([0.5, 0.5], [0.1, 0.6], None, 'eta_max'),
    ([0.5, 0.5], [0.1], None, 'same length'),
    ([0.5, 0.5], [0.1, 0.1], 2, '2 entries but a plan of N = 2 slots needs N \\+ 1 = 3'),
])
def test_validate_schedule_rejects_with_reason(tau, eta, expected, match):
    with pytest.raises(ScheduleError, match=match):
        validate_schedule(Schedule(0.0, 0.5, 0, np.array(tau), np.array(eta)), 0.5, expected)


def test_validate_schedule_accepts_good_and_bad_slot():
    good = validate_schedule(_schedule([0.0, 1.0]), 0.5, 1)
    assert (good.num_slots, good.num_points) == (1, 2)
    with pytest.raises(ScheduleError, match='slot_s'):
        validate_schedule(_schedule([0.5], slot=0.0), 0.5)


# --- slot executor -------------------------------------------------------------------------
def test_executor_delivers_scheduled_bits_with_enough_energy():
    ex = SlotExecutor(BufferParams(1.0, 1.0, 1e-6))
    ex.set_schedule(_schedule([0.5, 0.5, 0.5], start=0.0))
    t = -0.5
    while t < 2.0:
        ex.advance(t, t + 0.03, 1e-5, 1000.0)
        t += 0.03
    assert ex.bits.bits == pytest.approx(1000.0 * 0.75, rel=1e-9)
    assert ex.shortened_total_s == 0.0
    assert ex.command_at(2.0).slot == 3 and ex.command_at(2.0).mode == Mode.HARVEST


def test_executor_shortens_when_buffer_empty_and_reports_it():
    pc = 1e-6
    ex = SlotExecutor(BufferParams(1.0, 0.0, pc))
    # Harvest 0.5 s at 2e-7 W -> 1e-7 J pays for 0.1 s of backscatter out of 0.5 s.
    ex.set_schedule(_schedule([0.5], start=0.0, slot=1.0))
    report = ex.advance(0.0, 1.0, 2e-7, 100.0)
    assert report.backscatter_s == pytest.approx(0.1)
    assert report.shortened_s == pytest.approx(0.4)
    assert ex.last_shortened_slot == 0 and ex.last_shortened_s == pytest.approx(0.4)
    assert ex.buffer.energy_j >= 0.0
    # the rest of the phase was harvested, not backscattered
    assert ex.buffer.energy_j == pytest.approx(0.4 * 2e-7)
    assert ex.bits.bits == pytest.approx(10.0)


def test_executor_holds_backscatter_without_permission():
    ex = SlotExecutor(BufferParams(1.0, 1.0, 1e-6))
    ex.set_schedule(_schedule([1.0], start=0.0, slot=1.0))
    report = ex.advance(0.0, 1.0, 1e-5, 100.0, allow_backscatter=False)
    assert report.held_s == pytest.approx(1.0) and report.bits == 0.0
    assert report.command.mode == Mode.HARVEST


@seed(6)
@PROPERTY
@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=20),
       st.lists(st.floats(0.001, 0.2), min_size=5, max_size=60),
       st.floats(0.0, 5e-6), st.floats(0.0, 2e-6))
def test_executor_energy_never_negative_and_bits_bounded(tau, ticks, harvest_w, pc_w):
    ex = SlotExecutor(BufferParams(1e-3, 0.0, pc_w))
    sc = _schedule(tau, start=0.0, slot=0.5)
    ex.set_schedule(sc)
    t = -0.1
    for dt in ticks:
        report = ex.advance(t, t + dt, harvest_w, 500.0)
        assert ex.buffer.energy_j >= 0.0
        assert report.backscatter_s + report.shortened_s <= dt + 1e-12
        t += dt
    scheduled = sum(p.duration_s for p in segments(sc, -0.1, t) if p.mode == Mode.BACKSCATTER)
    assert ex.bits.backscatter_s == pytest.approx(scheduled - ex.shortened_total_s, abs=1e-9)
    assert ex.bits.bits <= 500.0 * scheduled + 1e-9


# --- kinematics ----------------------------------------------------------------------------
def test_reference_interpolates_and_holds_outside():
    path = TimedPath.from_slots(1.0, 0.5, np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]]))
    q, v = reference_at(path, 0.0)
    assert np.allclose(q, [0, 0]) and np.allclose(v, 0)
    q, v = reference_at(path, 1.25)
    assert np.allclose(q, [0.5, 0.0]) and np.allclose(v, [2.0, 0.0])
    q, v = reference_at(path, 1.75)
    assert np.allclose(q, [1.0, 1.0]) and np.allclose(v, [0.0, 4.0])
    q, v = reference_at(path, 5.0)
    assert np.allclose(q, [1.0, 2.0]) and np.allclose(v, 0)


def test_timed_path_rejects_bad_input():
    with pytest.raises(ValueError, match='increase'):
        TimedPath(np.array([0.0, 0.0]), np.zeros((2, 2)))
    with pytest.raises(ValueError, match='finite'):
        TimedPath(np.array([0.0, 1.0]), np.array([[0.0, np.nan], [0.0, 0.0]]))
    with pytest.raises(ValueError, match='shapes'):
        TimedPath(np.array([0.0, 1.0]), np.zeros((3, 2)))
    with pytest.raises(ValueError, match='vehicle.wind_mps'):
        VehicleParams(1.0, wind_mps=(1.0, float('inf')))
    with pytest.raises(ValueError, match='scenario.max_speed_mps'):
        VehicleParams(0.0)


def test_vehicle_tracks_plan_exactly_without_wind():
    q = np.array([[0.0, 10.0], [5.0, 10.0], [10.0, 10.0], [10.0, 10.0]])
    path = TimedPath.from_slots(0.0, 0.5, q)
    veh = KinematicVehicle(VehicleParams(max_speed_mps=10.0), q[0], np.random.default_rng(0))
    veh.set_path(path)
    t = -0.2
    while t < 2.0:
        veh.step(t, 0.05)
        t += 0.05
        assert np.linalg.norm(veh.position_xy_m - veh.reference(t)) < 1e-6


def test_tracking_velocity_feedback_and_limit():
    path = TimedPath.from_slots(0.0, 1.0, np.array([[0.0, 0.0], [1.0, 0.0]]))
    q_ref, v = tracking_velocity(path, 0.5, np.array([0.5, -1.0]), 2.0, 100.0)
    assert np.allclose(q_ref, [0.5, 0.0]) and np.allclose(v, [1.0, 2.0])
    _, v = tracking_velocity(path, 0.5, None, 2.0, 100.0)
    assert np.allclose(v, [1.0, 0.0])
    _, v = tracking_velocity(path, 0.5, np.array([0.5, -100.0]), 2.0, 3.0)
    assert np.linalg.norm(v) == pytest.approx(3.0)
    assert np.allclose(limit_speed(np.array([3.0, 4.0]), 0.0), 0.0)


@seed(7)
@PROPERTY
@given(st.floats(-8.0, 8.0), st.floats(-8.0, 8.0), st.floats(0.0, 3.0),
       st.integers(0, 2**16), st.floats(0.01, 0.3))
def test_vehicle_never_exceeds_speed_limit_with_wind(wx, wy, gust, rng_seed, dt):
    q = np.array([[0.0, 10.0], [4.0, 10.0], [8.0, 6.0], [8.0, 6.0]])
    veh = KinematicVehicle(VehicleParams(5.0, (wx, wy), gust, 1.0, 2.0), q[0],
                           np.random.default_rng(rng_seed))
    veh.set_path(TimedPath.from_slots(0.0, 1.0, q))
    t = 0.0
    for _ in range(30):
        before = veh.position_xy_m.copy()
        after = veh.step(t, dt)
        assert np.linalg.norm(after - before) <= 5.0 * dt * (1 + 1e-9)
        t += dt


def test_wind_pushes_hovering_vehicle_off_plan_by_wind_over_gain():
    veh = KinematicVehicle(VehicleParams(10.0, (2.0, 0.0), position_gain_per_s=1.0),
                           np.array([0.0, 0.0]), np.random.default_rng(1))
    veh.set_path(TimedPath.from_slots(0.0, 1.0, np.array([[0.0, 0.0], [0.0, 0.0]])))
    for k in range(200):
        veh.step(0.05 * k, 0.05)
    assert np.allclose(veh.position_xy_m, [2.0, 0.0], atol=1e-3)


def test_gusts_are_seeded():
    params = VehicleParams(10.0, (0.0, 0.0), 1.0, 1.0)
    runs = []
    for _ in range(2):
        veh = KinematicVehicle(params, np.zeros(2), np.random.default_rng(42))
        for k in range(20):
            veh.step(0.1 * k, 0.1)
        runs.append(veh.position_xy_m)
    assert np.array_equal(runs[0], runs[1]) and np.linalg.norm(runs[0]) > 0.0


# --- frames --------------------------------------------------------------------------------
def test_enu_ned_mapping():
    assert np.allclose(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    assert np.allclose(ned_to_enu(enu_to_ned([[1.0, 2.0, 3.0]])), [[1.0, 2.0, 3.0]])
    with pytest.raises(ValueError):
        enu_to_ned([1.0, 2.0])
    assert yaw_enu_to_ned(0.0) == pytest.approx(math.pi / 2)  # facing east
    assert yaw_enu_to_ned(math.pi / 2) == pytest.approx(0.0)  # facing north


@seed(8)
@PROPERTY
@given(st.floats(-10.0, 10.0))
def test_yaw_round_trip_and_quaternion(yaw):
    assert math.cos(yaw_ned_to_enu(yaw_enu_to_ned(yaw)) - yaw) == pytest.approx(1.0)
    wrapped = quaternion_xyzw_to_yaw(*yaw_to_quaternion_xyzw(yaw))
    assert -math.pi < wrapped <= math.pi
    assert math.cos(wrapped - yaw) == pytest.approx(1.0)
    assert math.sin(wrapped - yaw) == pytest.approx(0.0, abs=1e-9)


# --- channel -------------------------------------------------------------------------------
def test_channel_none_is_lemma1_and_rician_tends_to_los():
    sc = Scenario.from_config(load_config())
    q = np.array([8.0, 4.0])
    none = sample_channel(sc, q, True, 0.4)
    assert none.rate_bps == float(downlink_rate_bps(sc, q, 0.4))
    assert none.harvested_power_w == float(harvest_power_w(sc, q))
    assert none.uplink_rate_bps == float(uplink_rate_bps(sc, q))
    assert sample_channel(sc, q, False, 0.4).rate_bps == 0.0
    # K -> infinity: |h|^2 -> 1, the instantaneous SNR lacks Lemma 1's e^{-E} factor.
    los = sample_channel(sc, q, True, 0.4, 'rician', 200.0, np.random.default_rng(0))
    snr = float(downlink_snr(sc, q, 0.4)) * math.exp(EULER_GAMMA)
    assert los.rate_bps == pytest.approx(sc.bandwidth_hz * math.log2(1.0 + snr), rel=1e-9)
    assert los.harvested_power_w == pytest.approx(none.harvested_power_w, rel=1e-9)
    assert los.uplink_rate_bps == pytest.approx(none.uplink_rate_bps, rel=1e-9)
    a = sample_channel(sc, q, True, 0.4, 'rician', 0.0, np.random.default_rng(5))
    b = sample_channel(sc, q, True, 0.4, 'rician', 0.0, np.random.default_rng(5))
    assert a == b and a.gain_su != 1.0
    with pytest.raises(ValueError, match='channel.fading'):
        sample_channel(sc, q, True, 0.4, 'rayleigh')
    with pytest.raises(ValueError, match='Generator'):
        sample_channel(sc, q, True, 0.4, 'rician')
