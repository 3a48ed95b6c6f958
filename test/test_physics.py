"""The physics package (uavbc_ros/core/physics): each formula once, for numpy and CasADi.

* every ``harvest.model`` choice of the configuration schema has exactly one HarvestModel
  class, and every class a choice;
* each model's slope is the derivative of its value (central differences), and the CasADi
  evaluation of the same code gives the numpy values;
* the generated part of plan_candidate.h is that of physics/kernel_layout.py;
* adding a harvest model takes one class and one schema choice: a toy model added exactly
  so (the worked example of docs/design.md) plans, with the candidate kernel declining it
  loudly (a RuntimeWarning naming it) and the numpy path evaluating it.
"""

import dataclasses
import math
from pathlib import Path
import subprocess
import sys
import warnings

import casadi as ca
import numpy as np
import pytest

from uavbc_ros.core import candidate, config, model, physics, reference_ipopt
from uavbc_ros.core.config import Config
from uavbc_ros.core.model import Scenario
from uavbc_ros.core.physics import kernel_layout
from uavbc_ros.core.planning.planner import plan_mission, Planner

REPO = Path(__file__).resolve().parents[1]
#: received powers from far away to next to the source [W] (P_s omega_0 H^-alpha at most)
P_IN_W = np.geomspace(1e-9, 1e-1, 400)


def _scenario(name: str) -> Scenario:
    return Scenario.from_config(Config.from_flat({'harvest.model': name}))


def test_schema_choices_are_the_registered_models():
    """Harvest.model offers exactly the models that have a class (and so a formula)."""
    choices = config.SCHEMA['harvest.model'].choices
    assert sorted(choices) == sorted(physics.HARVEST_MODELS)
    with pytest.raises(ValueError, match="harvest.model 'nope' has no HarvestModel class"):
        physics.harvest_model('nope')


@pytest.mark.parametrize('name', sorted(physics.HARVEST_MODELS))
def test_slope_is_the_derivative_of_the_value(name):
    """dP_h/dP_in and dP_h/d(d^2) of each model against central differences."""
    sc = _scenario(name)
    hm = physics.harvest_model(name)
    h = 1e-6 * np.maximum(P_IN_W, 1e-3)      # the sigmoid bends over 1 / beta ~ 1e-3 W
    numeric = (hm.power_w(sc, P_IN_W + h) - hm.power_w(sc, P_IN_W - h)) / (2.0 * h)
    np.testing.assert_allclose(hm.slope(sc, P_IN_W), numeric, rtol=1e-6,
                               atol=1e-9 * np.max(np.abs(numeric)))
    d2 = np.geomspace(sc.altitude_m ** 2, 1e7, 300)
    g, dg = physics.harvest_power_and_slope(sc, d2)
    hd = 1e-6 * d2
    numeric = ((physics.harvest_power_and_slope(sc, d2 + hd)[0]
                - physics.harvest_power_and_slope(sc, d2 - hd)[0]) / (2.0 * hd))
    np.testing.assert_allclose(dg, numeric, rtol=1e-5, atol=1e-9 * np.max(np.abs(numeric)))
    np.testing.assert_allclose(g, model.harvest_power_from_input_w(
        sc, physics.received_power_w(sc, d2)), rtol=1e-14)


@pytest.mark.parametrize('name', sorted(physics.HARVEST_MODELS))
def test_casadi_and_numpy_evaluate_the_same_code(name):
    """The symbolic model of reference_ipopt gives model.py's numbers (eqs. 3, 7, 8, Lemma 1)."""
    cfg = Config.from_flat({'harvest.model': name, 'scenario.duration_s': 20.0,
                            'radio.path_loss_exponent': 2.3})
    sc = Scenario.from_config(cfg)
    rng = np.random.default_rng(5)
    q = rng.uniform(-300.0, 300.0, (sc.num_slots + 1, 2))
    tau = rng.uniform(0.0, 1.0, sc.num_slots + 1)
    eta = rng.uniform(0.0, sc.eta_max, sc.num_slots + 1)
    terms = reference_ipopt.symbolic_terms(sc)
    delivered, uplink, slot_energy = terms(q[:, 0], q[:, 1], tau, eta)
    slot_s = sc.slot_s
    assert float(delivered) * 1e6 == pytest.approx(
        float(np.sum(tau * slot_s * model.downlink_rate_bps(sc, q, eta))), rel=1e-12)
    assert float(uplink) * 1e6 == pytest.approx(
        float(np.sum(tau * slot_s * model.uplink_rate_bps(sc, q))), rel=1e-12)
    want = model.harvested_energy_j(sc, q, tau) - model.consumed_energy_j(sc, tau)
    np.testing.assert_allclose(np.asarray(slot_energy).ravel() * 1e-6, want, rtol=1e-12,
                               atol=1e-15)
    x = ca.SX.sym('p', 3)
    hm = physics.harvest_model(name)
    f = ca.Function('ph', [x], [hm.power_w(sc, x, xp=physics.CASADI)])
    np.testing.assert_allclose(np.asarray(f(P_IN_W[:3])).ravel(),
                               hm.power_w(sc, P_IN_W[:3]), rtol=1e-14)


def test_kernel_header_is_generated_from_the_layout():
    """plan_candidate.h's parameter X-macro and model codes are kernel_layout.py's."""
    out = subprocess.run([sys.executable, str(REPO / 'scripts' / 'gen_kernel_layout.py'),
                          '--check'], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    text = (REPO / 'uavbc_ros' / 'core' / 'solvers' / 'plan_candidate.h').read_text()
    assert kernel_layout.header_block() in text
    assert len(kernel_layout.PARAMETER_NAMES) == len(set(kernel_layout.PARAMETER_NAMES))
    assert candidate.KERNEL_HARVEST_MODELS == {'linear': 0.0, 'nonlinear': 1.0}


def test_a_library_of_another_layout_is_refused_by_name():
    """Names the layout does not define: a CandidateKernelError that lists them."""
    sc = _scenario('linear')
    names = kernel_layout.PARAMETER_NAMES[:-1] + ('end_z_m',)
    with pytest.raises(ValueError, match=r"unknown here: \['end_z_m'\].*not read: "
                                         r"\['end_y_m'\]"):
        kernel_layout.parameter_array(sc, names)
    assert kernel_layout.parameter_array(sc, kernel_layout.PARAMETER_NAMES).shape == (
        len(kernel_layout.CANDIDATE_PARAMETERS),)


# --- the worked example of docs/design.md ("Adding a harvest model") ----------------------
@pytest.fixture
def toy_model(monkeypatch):
    """Add harvest model ``saturating_exp`` as docs/design.md says: a class and a choice."""
    class SaturatingExpHarvest(physics.HarvestModel):
        """P_h = Xi (1 - exp(-mu P_in / Xi)): mu P_in when small, saturating at Xi."""

        name = 'saturating_exp'

        def power_w(self, sc, p_in_w, xp=np):
            """Return Xi (1 - exp(-mu P_in / Xi))."""
            x = sc.efficiency / sc.max_harvest_w
            return sc.max_harvest_w * (1.0 - xp.exp(-x * p_in_w))

        def slope(self, sc, p_in_w, xp=np):
            """Return mu exp(-mu P_in / Xi)."""
            return sc.efficiency * xp.exp(-sc.efficiency / sc.max_harvest_w * p_in_w)

    field = config.SCHEMA['harvest.model']
    monkeypatch.setitem(config.SCHEMA, 'harvest.model', dataclasses.replace(
        field, choices=field.choices + ('saturating_exp',)))
    yield SaturatingExpHarvest
    del physics.HARVEST_MODELS['saturating_exp']


def test_a_toy_model_added_as_documented_plans(toy_model):
    """One class and one schema choice: the planner and the IPOPT reference use it.

    The candidate kernel does not implement it: a RuntimeWarning naming the model, and the
    numpy path evaluates the candidates (never another model's numbers).
    """
    cfg = Config.from_flat({'harvest.model': 'saturating_exp', 'scenario.duration_s': 40.0})
    sc = Scenario.from_config(cfg)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        plan = plan_mission(cfg, planner=Planner())
    assert any("harvest.model 'saturating_exp'" in str(w.message) for w in caught)
    assert plan.feasible, plan.evaluation.failed()
    p_in = model.received_power_w(sc, plan.q_xy_m)
    toy = sc.max_harvest_w * (1.0 - np.exp(-sc.efficiency / sc.max_harvest_w * p_in))
    np.testing.assert_array_equal(model.harvest_power_w(sc, plan.q_xy_m), toy)
    margin = model.energy_margin_j(sc, plan.q_xy_m, plan.tau)
    assert margin.min() >= -1e-9
    linear = plan_mission(cfg.updated({'harvest.model': 'linear'}), planner=Planner())
    assert plan.objective_bits <= linear.objective_bits * (1.0 + 1e-6)   # P_h <= mu P_in
    slot_energy = reference_ipopt.symbolic_terms(sc)(plan.q_xy_m[:, 0], plan.q_xy_m[:, 1],
                                                     plan.tau, plan.eta)[2]
    np.testing.assert_allclose(np.asarray(slot_energy).ravel() * 1e-6,
                               (1.0 - plan.tau) * sc.slot_s * toy
                               - plan.tau * sc.slot_s * sc.circuit_power_w,
                               rtol=1e-12, atol=1e-15)
    assert math.isfinite(plan.objective_bits) and plan.objective_bits > 0.0
