"""The public Python API and the registry of planning schemes.

Lazy exports, the examples of docs/python_api.md, the per-slot arrays of PlanResult and of
``uavbc plan --out``, and schemes registered without an edit of the planner.
"""

import json
import math
import os
from pathlib import Path
import re
import subprocess
import sys

import numpy as np
from package_info import REPO_ROOT
import pytest

import uavbc_ros
from uavbc_ros import cli
from uavbc_ros.core.config import load_config
from uavbc_ros.core.model import EULER_GAMMA, straight_line
from uavbc_ros.core.planning import schemes
from uavbc_ros.core.planning.planner import plan_mission, Planner, replan
from uavbc_ros.core.planning.schemes import register_scheme, Scheme, unregister_scheme

VENV_BIN = Path(sys.executable).parent
DOC = REPO_ROOT / 'docs' / 'python_api.md'
HEAVY = ('numpy', 'scipy', 'cvxpy', 'clarabel', 'matplotlib', 'rclpy', 'dask', 'tqdm')
#: A short mission: 40 slots of 0.5 s.
SHORT = {'scenario.duration_s': 20.0}
#: Fields of the ``uavbc plan --out`` JSON before schema_version 2.
VERSION_1_FIELDS = ('status', 'feasible', 'scheme', 'message', 'objective_bits',
                    'served_bits', 'uplink_bits', 'iterations', 'first_slot', 'solve_time_s',
                    'timings_s', 'history_bits', 'q_xy_m', 'tau', 'eta', 'constraints',
                    'config')
PER_SLOT = ('slot_start_s', 'harvested_energy_j', 'stored_energy_j', 'backscatter_rate_bps',
            'bits_per_slot')


def _python(code: str, cwd=None) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND='Agg')
    return subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          cwd=cwd or REPO_ROOT, env=env, timeout=300)


# --- exports -------------------------------------------------------------------------------
def test_import_is_cheap_and_the_api_loads_on_first_use():
    """``import uavbc_ros`` loads no numerical or plotting library; each name resolves."""
    proc = _python(
        'import sys, uavbc_ros\n'
        'print(sorted(m for m in {!r} if m in sys.modules))\n'
        'from uavbc_ros import load_config, plan_mission, evaluate_plan, PlanResult\n'
        'print("matplotlib" in sys.modules)\n'
        'from uavbc_ros import plot_plan\n'
        'print("matplotlib" in sys.modules)\n'.format(HEAVY))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split('\n')[:3] == ['[]', 'False', 'False']
    for name in ('load_config', 'plan_mission', 'evaluate_plan', 'PlanResult', 'plot_plan',
                 'register_scheme', 'Scheme'):
        assert name in uavbc_ros.__all__ and name in dir(uavbc_ros)
        assert callable(getattr(uavbc_ros, name))
    assert uavbc_ros.plan_mission is plan_mission
    with pytest.raises(AttributeError):
        uavbc_ros.no_such_name  # noqa: B018


@pytest.mark.parametrize('words', [['--help'], ['plan', '--help'], ['sweep', '--help']])
def test_cli_help_imports_no_solver_plotting_or_ros(words):
    """``uavbc --help`` and the subcommand help of plan and sweep parse without the stack."""
    proc = _python(
        'import sys\n'
        'from uavbc_ros import cli\n'
        'try:\n'
        '    cli.main({!r})\n'
        'except SystemExit as exc:\n'
        '    assert exc.code in (0, None), exc.code\n'
        'print("LOADED", sorted(m for m in {!r} if m in sys.modules))\n'.format(words, HEAVY))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith('usage: uavbc')
    assert proc.stdout.strip().splitlines()[-1] == 'LOADED []'


# --- the documented examples ---------------------------------------------------------------
def _doc_blocks() -> list:
    return re.findall(r'^```python\n(.*?)^```', DOC.read_text(), re.M | re.S)


@pytest.mark.slow
def test_doc_examples_run(tmp_path):
    """Every ``python`` block of docs/python_api.md runs, in order, in one interpreter."""
    blocks = _doc_blocks()
    assert len(blocks) >= 5, 'expected the plan, check, compare, plot and scheme examples'
    script = tmp_path / 'examples.py'
    script.write_text('\n\n'.join(blocks))
    env = dict(os.environ, MPLBACKEND='Agg')
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                          text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'proposed serves' in proc.stdout and 'straight line:' in proc.stdout
    png = tmp_path / 'plan.png'
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 10000


def test_plot_plan_draws_the_plan_on_given_axes():
    """plot_plan draws the plan's waypoints (coloured by tau) on the Axes it is given."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.figure import Figure

    result = plan_mission(load_config(overrides=SHORT))
    ax = Figure().subplots()
    assert uavbc_ros.plot_plan(result, ax=ax) is ax
    path = ax.lines[0].get_xydata()
    assert np.array_equal(path, result.q_xy_m)
    dots = ax.collections[0]
    assert np.array_equal(dots.get_offsets(), result.q_xy_m)
    assert np.array_equal(dots.get_array(), result.tau)
    labels = [line.get_label() for line in ax.lines]
    assert 'source S' in labels and 'destination D' in labels


# --- per-slot arrays -----------------------------------------------------------------------
def _independent_per_slot(cfg, q, tau, eta):
    """Eq. 3, 5, 7 and 8 and Lemma 1 written out from the configuration, in plain numpy."""
    s, r = cfg.scenario, cfg.radio
    omega0 = 10 ** (r.ref_gain_db / 10)
    noise_w = 10 ** (r.noise_power_dbw / 10)
    alpha = r.path_loss_exponent
    d_su = np.sqrt(s.altitude_m ** 2 + np.sum((q - np.array(s.source_xy_m)) ** 2, axis=1))
    d_ud = np.sqrt(s.altitude_m ** 2 + np.sum((q - np.array(s.destination_xy_m)) ** 2, axis=1))
    p_in = r.source_power_w * omega0 * d_su ** -alpha
    assert cfg.harvest.model == 'linear'
    harvested = (1 - tau) * s.slot_s * cfg.harvest.efficiency * p_in
    used = tau * s.slot_s * cfg.backscatter.circuit_power_w
    stored = cfg.buffer.initial_energy_j + np.cumsum(harvested - used)
    theta = math.exp(-EULER_GAMMA) * omega0 ** 2 / noise_w
    rate = r.bandwidth_hz * np.log2(1 + theta * eta * r.source_power_w
                                    / (d_su ** alpha * d_ud ** alpha))
    return harvested, stored, rate, tau * s.slot_s * rate


def test_per_slot_arrays_match_the_model_written_out():
    """harvested/stored energy, rate and bits per slot: against eq. 3-8 and Lemma 1."""
    cfg = load_config(overrides={'scenario.duration_s': 30.0, 'buffer.initial_energy_j': 1e-5})
    result = plan_mission(cfg)
    n1 = cfg.num_slots + 1
    harvested, stored, rate, bits = _independent_per_slot(cfg, result.q_xy_m, result.tau,
                                                          result.eta)
    assert result.harvested_energy_j.shape == (n1,)
    np.testing.assert_allclose(result.harvested_energy_j, harvested, rtol=1e-12)
    np.testing.assert_allclose(result.stored_energy_j, stored, rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(result.backscatter_rate_bps, rate, rtol=1e-12)
    np.testing.assert_allclose(result.bits_per_slot, bits, rtol=1e-12)
    assert result.bits_per_slot.sum() == pytest.approx(result.objective_bits, rel=1e-12)
    np.testing.assert_allclose(result.slot_start_s, np.arange(n1) * 0.5)
    assert result.stored_energy_j.min() >= -1e-12       # the plan is energy-causal
    assert result.harvested_energy_j.max() > 0.0 and result.bits_per_slot.max() > 0.0


def test_per_slot_arrays_of_a_replan_cover_the_replanned_slots():
    """first_slot = k: the arrays have N + 1 - k entries, starting at k delta_t."""
    cfg = load_config(overrides=SHORT)
    first = plan_mission(cfg)
    k = 10
    again = replan(cfg, first, k, first.q_xy_m[k], float(first.stored_energy_j[k - 1]))
    n_rest = cfg.num_slots + 1 - k
    assert again.bits_per_slot.shape == (n_rest,)
    assert again.slot_start_s[0] == pytest.approx(k * 0.5)
    np.testing.assert_allclose(again.bits_per_slot.sum(), again.objective_bits, rtol=1e-12)


def test_plan_json_has_schema_version_every_old_field_and_the_per_slot_arrays(tmp_path):
    """``uavbc plan --out``: schema_version 2, the version 1 fields, per-slot arrays."""
    out = tmp_path / 'plan.json'
    proc = subprocess.run([str(VENV_BIN / 'uavbc'), 'plan', '--set', 'scenario.duration_s=30',
                           '--out', str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    assert data['schema_version'] == 2
    missing = [k for k in VERSION_1_FIELDS if k not in data]
    assert not missing, missing
    cfg = load_config(overrides={'scenario.duration_s': 30.0})
    n1 = cfg.num_slots + 1
    for key in PER_SLOT:
        assert len(data[key]) == n1, key
    q, tau, eta = (np.array(data[k]) for k in ('q_xy_m', 'tau', 'eta'))
    harvested, stored, rate, bits = _independent_per_slot(cfg, q, tau, eta)
    np.testing.assert_allclose(data['harvested_energy_j'], harvested, rtol=1e-12)
    np.testing.assert_allclose(data['stored_energy_j'], stored, rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(data['backscatter_rate_bps'], rate, rtol=1e-12)
    np.testing.assert_allclose(data['bits_per_slot'], bits, rtol=1e-12)
    assert sum(data['bits_per_slot']) == pytest.approx(data['objective_bits'], rel=1e-12)


# --- evaluate_plan -------------------------------------------------------------------------
def test_evaluate_plan_takes_a_config_and_finds_a_violation():
    """The API's evaluate_plan on a Config: the planner's plan holds, a too-fast one not."""
    cfg = load_config(overrides=SHORT)
    result = plan_mission(cfg)
    ok = uavbc_ros.evaluate_plan(cfg, result.q_xy_m, result.tau, result.eta)
    assert ok.feasible and ok.objective_bits == pytest.approx(result.objective_bits, rel=1e-12)
    fast = result.q_xy_m.copy()
    fast[5] += [3.0 * cfg.scenario.max_speed_mps * cfg.scenario.slot_s, 0.0]  # > V_max dt
    bad = uavbc_ros.evaluate_plan(cfg, fast, result.tau, result.eta)
    assert not bad.feasible and not bad.constraints['speed'].holds
    assert bad.constraints['speed'].max_violation > 0.0


# --- the scheme registry -------------------------------------------------------------------
@pytest.fixture
def toy_schemes():
    """Two toy schemes, removed again after the test."""
    made = [register_scheme(Scheme('toy-straight', 'tau, eta on the straight line',
                                   trajectory=straight_line)),
            register_scheme(Scheme('toy-half-power', 'fixed tau at half the source power',
                                   scenario=lambda sc: sc.replace(
                                       source_power_w=sc.source_power_w / 2),
                                   fixed_tau=True))]
    yield made
    for scheme in made:
        unregister_scheme(scheme.name)


def test_a_registered_scheme_is_planned_without_planner_edits(toy_schemes):
    """The planner applies a registered scheme's trajectory, scenario change and fixed tau."""
    cfg = load_config(overrides=SHORT)
    planner = Planner()
    line = plan_mission(cfg, 'toy-straight', planner=planner)
    assert line.scheme == 'toy-straight' and line.iterations == 0
    assert np.array_equal(line.q_xy_m, straight_line(line.scenario))
    assert line.evaluation.failed() in ([], ['demand'])  # flyable; 20 s may be too short
    # the same plan as fixed-trajectory gives on that path: exact tau/eta on a fixed path
    moved = register_scheme(Scheme('toy-midpoint', 'fixed-trajectory copy',
                                   trajectory=schemes.SCHEMES['fixed-trajectory'].trajectory))
    try:
        copy = plan_mission(cfg, 'toy-midpoint', planner=planner)
    finally:
        unregister_scheme(moved.name)
    reference = plan_mission(cfg, 'fixed-trajectory', planner=planner)
    assert np.array_equal(copy.q_xy_m, reference.q_xy_m)
    assert copy.objective_bits == reference.objective_bits
    # scenario change + fixed tau: the fixed-tau benchmark of the half-power scenario
    half = plan_mission(cfg, 'toy-half-power', planner=planner)
    half_power_w = 0.5 * cfg.radio.source_power_w
    low = load_config(overrides=dict(SHORT, **{'radio.source_power_w': half_power_w}))
    expected = plan_mission(low, 'fixed-tau', planner=planner)
    assert np.allclose(half.tau, 0.5)
    assert half.scenario.source_power_w == pytest.approx(0.5 * cfg.radio.source_power_w)
    assert half.objective_bits == expected.objective_bits
    assert np.array_equal(half.q_xy_m, expected.q_xy_m)


def test_a_registered_scheme_is_a_cli_choice(toy_schemes, tmp_path, capsys):
    """``uavbc plan --scheme`` accepts a scheme registered in the same process."""
    out = tmp_path / 'plan.json'
    code = cli.main(['plan', '--scheme', 'toy-straight', '--set', 'scenario.duration_s=20',
                     '--out', str(out)])
    assert code in (0, 3), capsys.readouterr().err   # 3: the line misses the demand in 20 s
    data = json.loads(out.read_text())
    assert data['scheme'] == 'toy-straight' and data['iterations'] == 0


def test_registry_rejects_duplicates_and_unknown_names():
    """Re-registering a name needs replace=True; unknown names list the registered ones."""
    with pytest.raises(ValueError, match='already registered'):
        register_scheme(Scheme('proposed', 'again'))
    with pytest.raises(ValueError, match='built in'):
        unregister_scheme('no-cache')
    with pytest.raises(ValueError, match='scheme must be one of proposed, no-cache'):
        plan_mission(load_config(overrides=SHORT), 'no-such-scheme')
    assert schemes.BUILTIN == ('proposed', 'no-cache', 'fixed-tau', 'fixed-trajectory')
