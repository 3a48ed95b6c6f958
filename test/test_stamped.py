"""Accounting by stamps (core.execution.stamped) and its use by the slot executor (no rclpy).

* :class:`SampleHold`: zero-order hold on the stamps, freshness bound, order;
* :class:`SlotExecutor` over stamped intervals: the bits are the rate of the sample valid at
  each instant times the time, brute-forced on a fine grid;
* issue 20 D5: backscatter time not covered by a fresh rate sample is never credited, not
  even when a positive sample follows (the old rule credited a 10 s outage at once);
* :func:`lockstep_next_s`: the runner's steps hit every phase boundary;
* :func:`as_flown_bits` against a brute-force integral, and with the energy buffer against a
  slot-by-slot simulation.
"""

import math

import numpy as np
import pytest

from uavbc_ros.core.config import load_config
from uavbc_ros.core.execution.energy_buffer import BufferParams, DeliveredBits
from uavbc_ros.core.execution.executor_schedule import Schedule, SlotExecutor
from uavbc_ros.core.execution.stamped import (as_flown_bits, lockstep_next_s, phase_boundaries_s,
                                              SampleHold, StampedSample)
from uavbc_ros.core.model import downlink_rate_bps, harvest_power_w, Scenario


def _hold(samples, timeout_s=1.0):
    hold = SampleHold(timeout_s)
    for stamp, value in samples:
        assert hold.add(StampedSample(stamp, value))
    return hold


def test_hold_is_a_zero_order_hold_on_stamps_with_a_freshness_bound():
    hold = _hold([(1.0, 10.0), (1.5, 20.0), (4.0, 30.0)])
    assert hold.value_at(0.9) is None            # before the first sample
    assert hold.value_at(1.0) == 10.0
    assert hold.value_at(1.49) == 10.0
    assert hold.value_at(2.4) == 20.0
    assert hold.value_at(2.6) is None            # 1.1 s after its stamp: stale
    assert hold.pieces(1.2, 4.5) == [(1.2, 1.5, 10.0), (1.5, 2.5, 20.0), (2.5, 4.0, None),
                                     (4.0, 4.5, 30.0)]
    assert hold.covers(4.0) and not hold.covers(4.01)


def test_hold_refuses_reordered_samples_and_replaces_a_same_instant_one():
    hold = _hold([(1.0, 10.0), (2.0, 20.0)])
    assert not hold.add(StampedSample(1.5, 99.0))
    assert hold.refused == 1
    assert not hold.add(StampedSample(2.0, 20.0))     # the same sample again: no error
    assert hold.refused == 1
    assert hold.value_at(1.7) == 10.0
    hold.prune(2.5)
    assert hold.value_at(2.5) == 20.0


def _executor(pc_w=1e-6, energy_j=1.0, max_pending_s=math.inf):
    return SlotExecutor(BufferParams(10.0, energy_j, pc_w), max_pending_s=max_pending_s)


def test_executor_integrates_the_sample_valid_at_each_instant():
    # one slot of 1 s, backscatter over [10.4, 11.0); rate samples stamped inside it
    ex = _executor()
    ex.set_schedule(Schedule(10.0, 1.0, 0, np.array([0.6]), np.array([0.3])))
    rate = _hold([(10.0, 0.0), (10.5, 100.0), (10.8, 300.0)])
    harvest = _hold([(10.0, 1e-3)])
    ex.advance(9.9, 11.2, harvest, rate)
    # brute force on a 1 us grid
    t = np.arange(10.4, 11.0, 1e-6) + 0.5e-6
    values = np.array([rate.value_at(x) for x in t[::1000]])
    brute = float(np.sum(np.repeat(values, 1000)) * 1e-6)
    # [10.4, 10.5) is the head of the run at rate 0, credited at the first positive sample
    assert ex.bits.bits == pytest.approx(0.1 * 100.0 + brute, rel=1e-9)
    # harvest [10.0, 10.4) only: nothing before the first sample, stale from 11.0 on
    assert ex.buffer.harvested_j == pytest.approx(1e-3 * 0.4, rel=1e-9)
    assert ex.unpowered_total_s == pytest.approx(0.1 + 0.2, rel=1e-9)


def test_d5_outage_is_never_credited_and_the_channel_counts_as_stale():
    # 20 slots of 1 s, all backscatter; the channel stops after 3 s and returns at 13 s
    ex = _executor(max_pending_s=1.0)
    ex.set_schedule(Schedule(0.0, 1.0, 0, np.ones(20), np.full(20, 0.2)))
    rate = SampleHold(1.0)
    harvest = SampleHold(1.0)
    t = 0.0
    step = 0.02
    for k in range(1000):
        t_next = round((k + 1) * step, 9)
        if not 3.0 <= t < 13.0:
            rate.add(StampedSample(t, 1000.0))
            harvest.add(StampedSample(t, 0.0))
        ex.advance(t, t_next, harvest, rate)
        t = t_next
    # covered: [0, 3), the last sample (2.98 s) held while fresh (< 1 s), then [13, 20)
    assert ex.bits.bits == pytest.approx(1000.0 * (3.98 + 7.0), rel=1e-9)
    assert ex.uncovered_total_s == pytest.approx(9.02, abs=1e-6)
    assert ex.bits.backscatter_s == pytest.approx(20.0, abs=1e-6)


def test_d5_pending_head_is_bounded():
    bits = DeliveredBits(max_pending_s=0.5)
    bits.add(0.3, 0.0)
    assert bits.add(0.1, 100.0) == pytest.approx(40.0)    # short head: credited
    bits.end_run()
    bits.add(0.4, 0.0)
    bits.add(0.4, 0.0)                                      # head of 0.8 s > 0.5 s
    assert bits.add(0.1, 100.0) == pytest.approx(10.0)    # only the measured time
    assert bits.dropped_pending_s == pytest.approx(0.8)


def test_lockstep_steps_hit_every_phase_boundary():
    tau = np.array([0.3, 0.0, 1.0, 0.55])
    bounds = phase_boundaries_s(2.0, 0.5, tau)
    t, steps = 1.9, []
    while t < 4.2:
        t = lockstep_next_s(t, 0.07, bounds)
        steps.append(t)
    assert np.all(np.diff(steps) > 0) and max(np.diff(steps)) <= 0.07 + 1e-9
    for b in bounds:
        assert np.min(np.abs(np.asarray(steps) - b)) < 1e-9, b


def test_as_flown_bits_is_the_integral_over_the_flown_poses():
    sc = Scenario.from_config(load_config())
    rng = np.random.default_rng(4)
    tau = rng.uniform(0.0, 1.0, 6)
    tau[2] = 0.0
    eta = rng.uniform(0.05, 0.5, 6)
    stamps = np.sort(rng.uniform(0.9, 4.5, 40))
    xy = rng.uniform(-50.0, 50.0, (40, 2))

    def rate(q, e):
        return downlink_rate_bps(sc, q, e)
    got = as_flown_bits(rate, 1.0, 0.5, tau, eta, stamps, xy)
    dt = 1e-5
    brute = 0.0
    for n in range(6):
        t = np.arange(1.0 + (n + 1 - tau[n]) * 0.5, 1.0 + (n + 1) * 0.5, dt) + dt / 2
        idx = np.clip(np.searchsorted(stamps, t, side='right') - 1, 0, 39)
        brute += float(np.sum(rate(xy[idx], np.full(t.size, eta[n]))) * dt)
    assert got == pytest.approx(brute, rel=1e-3)
    # at the planned positions, held over each slot, it is the model's objective
    q = rng.uniform(-50.0, 50.0, (6, 2))
    planned = float(np.sum(tau * 0.5 * rate(q, eta)))
    assert as_flown_bits(rate, 1.0, 0.5, tau, eta, 1.0 + 0.5 * np.arange(6), q) == \
        pytest.approx(planned, rel=1e-12)


def _brute_energy_bits(sc, params, t0, slot_s, tau, eta, stamps, xy, dt=1e-4):
    """Slot-by-slot energy buffer on a fine grid, written independently of SlotExecutor."""
    def pose(t):
        return xy[int(np.clip(np.searchsorted(stamps, t, side='right') - 1, 0, len(xy) - 1))]

    def power(t):
        return float(harvest_power_w(sc, pose(t)[None, :])[0])

    energy, bits = params.initial_energy_j, 0.0

    def harvest(e, t, d):
        return min(params.capacity_j, e + power(t) * d)
    for t in np.arange(stamps[0], t0, dt) + dt / 2:          # before t_0: harvest only
        energy = harvest(energy, t, dt)
    for n in range(len(tau)):
        switch = t0 + (n + 1 - tau[n]) * slot_s
        for t in np.arange(t0 + n * slot_s, switch, dt) + dt / 2:
            energy = harvest(energy, t, dt)
        dry = False
        for t in np.arange(switch, t0 + (n + 1) * slot_s, dt) + dt / 2:
            if dry:
                energy = harvest(energy, t, dt)
                continue
            rate = float(downlink_rate_bps(sc, pose(t)[None, :], eta[n])[0])
            if energy >= params.circuit_power_w * dt:
                energy -= params.circuit_power_w * dt
                bits += rate * dt
            else:
                granted = energy / params.circuit_power_w
                bits += rate * granted
                energy, dry = 0.0, True
                energy = harvest(energy, t, dt - granted)
    return bits


def test_as_flown_bits_with_a_buffer_that_runs_dry_is_the_slot_by_slot_simulation():
    # energy causality (eqs. 7-8) on the flown poses: the buffer is emptied in most slots
    # and the controller's rule (shorten the phase, harvest the rest of it) applies
    sc = Scenario.from_config(load_config())
    rng = np.random.default_rng(7)
    tau = rng.uniform(0.3, 1.0, 6)
    eta = rng.uniform(0.05, 0.5, 6)
    stamps = np.sort(rng.uniform(0.9, 4.5, 40))
    xy = rng.uniform(-50.0, 50.0, (40, 2))
    p_h = float(np.mean(harvest_power_w(sc, xy)))
    params = BufferParams(1.0, 0.0, 3.0 * p_h)

    def rate(q, e):
        return downlink_rate_bps(sc, q, e)

    def harvest(q):
        return harvest_power_w(sc, q)
    got = as_flown_bits(rate, 1.0, 0.5, tau, eta, stamps, xy, harvest_power_of_xy=harvest,
                        buffer_params=params)
    unlimited = as_flown_bits(rate, 1.0, 0.5, tau, eta, stamps, xy)
    assert got < 0.9 * unlimited            # the buffer did run dry
    brute = _brute_energy_bits(sc, params, 1.0, 0.5, tau, eta, stamps, xy)
    assert got == pytest.approx(brute, rel=1e-3)


def test_as_flown_bits_with_ample_energy_is_the_unlimited_value():
    sc = Scenario.from_config(load_config())
    rng = np.random.default_rng(8)
    tau = rng.uniform(0.0, 1.0, 6)
    eta = rng.uniform(0.05, 0.5, 6)
    stamps = np.sort(rng.uniform(0.9, 4.5, 40))
    xy = rng.uniform(-50.0, 50.0, (40, 2))

    def rate(q, e):
        return downlink_rate_bps(sc, q, e)
    params = BufferParams(1.0, 1.0, float(sc.circuit_power_w))
    got = as_flown_bits(rate, 1.0, 0.5, tau, eta, stamps, xy,
                        harvest_power_of_xy=lambda q: harvest_power_w(sc, q),
                        buffer_params=params)
    assert got == pytest.approx(as_flown_bits(rate, 1.0, 0.5, tau, eta, stamps, xy),
                                rel=1e-12)
