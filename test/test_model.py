"""System model (Sec. II): Lemma 1 rates, harvesting (eq. 7), energy causality, fading."""

import dataclasses
import math

import numpy as np
import pytest

from uavbc_ros.core.config import Config, ConfigError, load_config, SCHEMA, SECTION_CLASSES
from uavbc_ros.core.model import (downlink_rate_bps, energy_margin_j, FLAT_KEYS,
                                  harvest_power_w, rician_power_gain, Scenario, straight_line,
                                  uplink_rate_bps, via_point)


def scenario(**sets):
    """Build the default scenario with dotted-key overrides."""
    return Scenario.from_config(load_config(overrides=sets))


def test_lemma1_rates_by_hand_at_midpoint():
    """Hand evaluation of Lemma 1 at q = (10, 0), H = 10, alpha = 2 (Sec. V values)."""
    sc = scenario()
    q = np.array([[10.0, 0.0]])
    d2 = 10.0 ** 2 + 5.0 ** 2                      # both links: 125 m^2
    omega0, noise, ps, eta = 1e-3, 1e-9, 5.0, 0.5
    theta = math.exp(-0.5772156649) * omega0 ** 2 / noise
    rd = 1e6 * math.log2(1 + theta * eta * ps / (d2 * d2))
    ru = 1e6 * math.log2(1 + omega0 * ps / d2 / noise)
    assert downlink_rate_bps(sc, q, eta)[0] == pytest.approx(rd, rel=1e-9)
    assert uplink_rate_bps(sc, q)[0] == pytest.approx(ru, rel=1e-9)
    assert rd == pytest.approx(124_100, rel=1e-3)  # ~0.124 Mbit/s backscatter rate


def test_literal_uplink_is_tiny():
    """docs/model.md D1: without the noise the uplink rate is ~tens of bit/s."""
    sc = scenario(**{'radio.uplink_noise_normalised': False})
    ru = uplink_rate_bps(sc, np.array([[5.0, 0.0]]))[0]
    assert 10.0 < ru < 1000.0


def test_path_loss_exponent_enters_both_hops():
    """Doubling alpha squares the path gain d^-alpha on each hop."""
    q = np.array([[3.0, 4.0]])
    a2 = scenario(**{'radio.path_loss_exponent': 2.0})
    a4 = scenario(**{'radio.path_loss_exponent': 4.0})
    p2 = harvest_power_w(a2, q)[0] / (0.9 * 5.0)
    p4 = harvest_power_w(a4, q)[0] / (0.9 * 5.0)
    # p = omega0 * d^-alpha:  p4 / omega0 == (p2 / omega0)^2
    assert p4 / 1e-3 == pytest.approx((p2 / 1e-3) ** 2, rel=1e-12)


def test_sigmoid_harvest_limits():
    """Eq. (7b): 0 at zero input, Xi at saturation, below the linear model at low power."""
    sc = scenario(**{'harvest.model': 'nonlinear', 'radio.source_power_w': 1e-12})
    assert harvest_power_w(sc, np.array([[5.0, 0.0]]))[0] == pytest.approx(0.0, abs=1e-15)
    big = scenario(**{'harvest.model': 'nonlinear', 'radio.source_power_w': 1e4,
                      'scenario.altitude_m': 1.0})
    assert harvest_power_w(big, np.array([[5.0, 0.0]]))[0] == pytest.approx(2.8e-3, rel=1e-6)


def test_energy_margin_is_prefix_sum_with_harvest_first():
    """Eq. (8) per slot (docs/model.md D3): slot n may spend what it harvests itself."""
    sc = scenario(**{'scenario.duration_s': 2.0})
    q = straight_line(sc)
    ph = harvest_power_w(sc, q)
    tau = ph / (ph + sc.circuit_power_w)          # every slot exactly balanced
    np.testing.assert_allclose(energy_margin_j(sc, q, tau), 0.0, atol=1e-18)
    tau_more = tau.copy()
    tau_more[0] += 1e-3
    assert energy_margin_j(sc, q, tau_more)[0] < 0


def test_rician_power_gain_unit_mean_and_k_limit():
    """Eq. (6): E|h~|^2 = 1 for any K; the variance shrinks as K grows."""
    rng = np.random.default_rng(5)
    for k in (0.0, 1.0, 10.0, 1000.0):
        g = rician_power_gain(k, 200_000, rng)
        assert g.mean() == pytest.approx(1.0, abs=0.01)
    assert rician_power_gain(1e6, 1000, rng).std() < 0.01
    # Rayleigh (K = 0): |h|^2 is exponential with unit mean, so its variance is 1
    assert rician_power_gain(0.0, 200_000, rng).var() == pytest.approx(1.0, abs=0.02)


def test_via_point_respects_speed_and_end_points():
    """The LFTra path flies start -> midpoint -> end within V_max."""
    for duration in (2.0, 3.0, 100.0):
        sc = scenario(**{'scenario.duration_s': duration})
        q = via_point(sc, np.array([10.0, 0.0]))
        assert q.shape == (sc.num_slots + 1, 2)
        assert np.allclose(q[0], sc.start_xy_m) and np.allclose(q[-1], sc.end_xy_m)
        assert np.max(np.linalg.norm(np.diff(q, axis=0), axis=1)) <= sc.step_m + 1e-9


def test_slot_distances_keep_the_module_functions_values():
    """The terms kept by SlotDistances are the module functions' values, bit for bit."""
    from uavbc_ros.core import model
    rng = np.random.default_rng(3)
    for harvest in ('linear', 'nonlinear'):
        sc = Scenario.from_config(Config.from_flat({'harvest.model': harvest,
                                                    'radio.path_loss_exponent': 2.2}))
        q = rng.uniform(-5.0, 25.0, (sc.num_slots + 1, 2))
        eta = rng.uniform(0.0, sc.eta_max, sc.num_slots + 1)
        d2 = model.squared_distances(sc, q)
        d2s, d2d = d2
        for _ in range(2):                    # computed, then taken from the memo
            assert np.array_equal(d2.uplink_rate_bps(), model.uplink_rate_bps(sc, q))
            assert np.array_equal(d2.harvest_power_w(), model.harvest_power_w(sc, q))
            assert np.array_equal(d2.downlink_snr(eta), model.downlink_snr(sc, q, eta))
            assert np.array_equal(model.downlink_snr_at(sc, q, eta, (d2s, d2d)),
                                  model.downlink_snr(sc, q, eta))


# --- Scenario composed of the configuration sections ----------------------------------------
MODEL_SECTIONS = ('scenario', 'radio', 'backscatter', 'harvest', 'cache', 'buffer')


def _other_value(key):
    """Return a valid value of ``key`` other than its default, and the config with it."""
    field = SCHEMA[key]
    default = field.default
    if field.kind == 'bool':
        candidates = [not default]
    elif field.choices:
        candidates = [c for c in field.choices if c != default]
    elif field.kind == 'xy':
        candidates = [[default[0] + 1.0, default[1] - 2.0]]
    else:
        candidates = [default * 0.5, default * 2, default + 1, 0.25, 1]
    for value in candidates:
        try:
            cfg = load_config(overrides={key: value})
        except ConfigError:
            continue
        if cfg.get(key) != default:
            return value, cfg
    raise AssertionError('no other valid value for ' + key)  # pragma: no cover


@pytest.mark.parametrize('key', [k for k in SCHEMA if k.split('.')[0] in MODEL_SECTIONS])
def test_every_model_key_reaches_the_scenario_through_its_section(key):
    """No hand copy: Scenario.from_config holds each key of the model sections as set."""
    value, cfg = _other_value(key)
    section, name = key.split('.', 1)
    sc = Scenario.from_config(cfg)
    assert getattr(getattr(sc, section), name) == cfg.get(key)
    assert getattr(sc, section) == SECTION_CLASSES[section].from_config(cfg)
    flat = [n for n, k in FLAT_KEYS.items() if k == key]
    for attribute in flat:
        assert np.array_equal(getattr(sc, attribute), cfg.get(key))


def test_scenario_flat_names_and_derived_values():
    """The flat names read their keys; the SI values are derived as in eqs. 5 and Lemma 1."""
    assert set(FLAT_KEYS.values()) <= set(SCHEMA)
    assert {f.name for f in dataclasses.fields(Scenario)} >= set(MODEL_SECTIONS)
    sc = scenario(**{'radio.ref_gain_db': -40, 'radio.noise_power_dbw': -100,
                     'scenario.duration_s': 20, 'scenario.slot_s': 0.25})
    assert sc.num_slots == 80 and sc.duration_s == 20.0
    assert sc.ref_gain == 10.0 ** (-40 / 10.0) and sc.noise_power_w == 10.0 ** (-100 / 10.0)
    assert sc.uplink_noise_w == sc.noise_power_w
    assert scenario(**{'radio.uplink_noise_normalised': False}).uplink_noise_w == 1.0
    assert sc.source_xy_m.dtype == float and sc.source_xy_m.shape == (2,)
    assert (sc.harvest_model, sc.max_harvest_w, sc.beta_per_w, sc.nu_w) == (
        sc.harvest.model, sc.harvest.max_power_w, sc.harvest.beta, sc.harvest.nu)
    assert Scenario() == Scenario.from_config(load_config())


def test_scenario_replace_changes_the_key_of_a_flat_name():
    """replace() takes flat names, fields and whole sections; the original is unchanged."""
    sc = scenario()
    moved = sc.replace(start_xy_m=np.array([1.5, -2.0]), sigma=0.0, num_slots=12,
                       harvest_model='toy', cache_credit_bits=3.0)
    assert moved.scenario.start_xy_m == [1.5, -2.0] and moved.start_xy_m.tolist() == [1.5, -2.0]
    assert (moved.cache.sigma, moved.num_slots, moved.harvest.model) == (0.0, 12, 'toy')
    assert moved.cache_credit_bits == 3.0 and moved.slot_s == sc.slot_s
    assert (sc.cache.sigma, sc.num_slots, sc.start_xy_m.tolist()) == (0.5, 200, [0.0, 10.0])
    radio = dataclasses.replace(sc.radio, source_power_w=1.0)
    assert sc.replace(radio=radio).source_power_w == 1.0
    with pytest.raises(TypeError):
        sc.replace(radio=radio, bandwidth_hz=2.0)
    with pytest.raises(TypeError):
        sc.replace(ref_gain=1.0)          # derived: change radio.ref_gain_db
