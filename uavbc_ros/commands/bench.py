"""``uavbc bench``: planner speed measured side by side with IPOPT (issue 7).

One run measures, on the configured scenario (default: Sec. V, LEH, N = 200):

* the full BCD plan (``solve_time_s``, median over repeats, first call reported apart
  because it builds the cvxpy subproblem), and NLEH against LEH;
* IPOPT (CasADi) on the full non-convex P1 from the same start, with a time cap
  (:mod:`uavbc_ros.core.reference.reference_ipopt`), in its sparse stored-energy form and (not with
  ``--quick``) in the literal cumulative form; the speed-up and the objective gap;
* a warm replan (core ``replan``) after a 2 m deviation with 150 slots left, both at a
  horizon length the planner has not seen yet (builds the subproblem) and at one it has;
* time versus N (each N in its own process, which also gives the peak memory; a process
  above the memory cap is stopped and reported) with a log-log least-squares exponent;
* the tau-step methods on one fixed trajectory: greedy / closed form / HiGHS LP and the
  same LP through cvxpy with Clarabel, ECOS and OSQP; the trajectory-step backends.

The targets of issue 7 are printed next to the numbers with PASS / FAIL.  Timings depend on
the machine and its load; the JSON records the load average before and after.  Exit
status 0 when every measurement ran, 1 when one failed, 2 for invalid input.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import platform
import statistics
import subprocess
import sys
import time
from typing import Any

import numpy as np

from uavbc_ros.commands.common import add_config_arguments, config_from_args, ConfigError, fail
from uavbc_ros.core.config import Config
from uavbc_ros.core.model import energy_margin_j, Scenario
from uavbc_ros.core.solvers.slot_ipm import describe_backend

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2

#: Errors of one solver run that the bench reports in its table instead of stopping.
_SOLVE_ERRORS = (RuntimeError, ValueError, ArithmeticError, ImportError)

#: Targets of issue 7: name -> (comparison, value, unit).
TARGETS = {
    'bcd_median_s': ('<=', 0.07, 's'),
    'nleh_over_leh': ('<=', 2.0, 'x'),
    'speedup_vs_ipopt': ('>=', 100.0, 'x'),
    'objective_gap_pct': ('>=', -0.05, '%'),
    'replan_s': ('<=', 0.020, 's'),
    'n2000_time_s': ('<=', 1.5, 's'),
    'n2000_peak_mb': ('<=', 500.0, 'MB'),
    'exponent': ('<=', 1.2, ''),
}

FULL = {'repeats': 15, 'ns': (50, 100, 200, 500, 1000, 2000, 4000), 'ipopt_cap_s': 120.0,
        'memory_n': 2000, 'literal_ipopt': True, 'scaling_repeats': 3, 'variants': True}
QUICK = {'repeats': 1, 'ns': (40, 70, 100), 'ipopt_cap_s': 20.0, 'memory_n': 100,
         'literal_ipopt': False, 'scaling_repeats': 1, 'variants': False}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the options of ``uavbc bench``."""
    add_config_arguments(parser)
    parser.add_argument('--quick', action='store_true',
                        help='1 repeat, N <= 100 in the sweep, no literal-form IPOPT and no '
                             'variants (to stay under a minute on a loaded 2-core machine)')
    parser.add_argument('--out', metavar='FILE', help='write all measurements as JSON')
    parser.add_argument('--plot', metavar='FILE', help='write the time-versus-N plot (PNG)')
    parser.add_argument('--markdown', metavar='FILE',
                        help='write the tables as Markdown (docs/performance.md: '
                             'scripts/gen_perf_doc.py renders them from --out)')
    parser.add_argument('--repeats', type=int, default=None,
                        help='timed repeats per measurement (default 15, --quick 1)')
    parser.add_argument('--ipopt-time-cap', type=float, default=None, metavar='SECONDS',
                        help='wall-time cap of each IPOPT solve (default 120, --quick 20)')
    parser.add_argument('--memory-cap-mb', type=float, default=6000.0, metavar='MB',
                        help='stop a time-versus-N process whose resident memory exceeds '
                             'this (default 6000); larger N are then skipped')
    parser.add_argument('--n-timeout', type=float, default=600.0, metavar='SECONDS',
                        help='stop a time-versus-N process after this long (default 600); '
                             'larger N are then skipped')
    parser.add_argument('--fleet', action='store_true',
                        help='measure the fleet planner instead (docs/model.md, Fleets): BCD '
                             'against IPOPT on 10 seeded K = 2 scenarios, the default mission '
                             'for K = 1..4, gains over the best single UB and independent '
                             'planning; --plot writes the gain plot')
    parser.add_argument('--max-n', type=int, default=None, metavar='N',
                        help='largest N of the time-versus-N sweep (default 4000, --quick 100)')


# --- measurements ---------------------------------------------------------------------------
def _median(values):
    return float(statistics.median(values)) if values else float('nan')


def measure_bcd(cfg: Config, planner, repeats: int) -> dict[str, Any]:
    """First (building) call and ``repeats`` further calls of ``plan_mission``."""
    from uavbc_ros.core.planning.planner import plan_mission
    first = plan_mission(cfg, planner=planner)
    runs = [plan_mission(cfg, planner=planner) for _ in range(repeats)]
    times = [r.solve_time_s for r in runs]
    last = runs[-1] if runs else first
    return {
        'harvest_model': cfg.harvest.model, 'num_slots': cfg.num_slots,
        'first_solve_time_s': first.solve_time_s, 'median_solve_time_s': _median(times),
        'min_solve_time_s': min(times) if times else first.solve_time_s,
        'solve_times_s': times, 'objective_bits': last.objective_bits,
        'iterations': last.iterations, 'status': last.status.value,
        'feasible': bool(last.feasible), 'timings_s': dict(last.timings_s),
        'plan': last,
    }


def measure_ipopt(cfg: Config, start: str, cap_s: float, energy_form: str) -> dict[str, Any]:
    """IPOPT on the full P1 / P2 from ``start`` with wall-time cap ``cap_s``."""
    from uavbc_ros.core.reference.reference_ipopt import solve_reference
    res = solve_reference(cfg, start, max_wall_time_s=cap_s, energy_form=energy_form)
    out = res.summary()
    out.update({'energy_form': energy_form, 'time_cap_s': cap_s,
                'num_slots': cfg.num_slots})
    return out


def measure_replan(cfg: Config, planner, previous, repeats: int, slots_left: int = 150,
                   deviation_m: float = 2.0) -> dict[str, Any]:
    """Warm replan after a ``deviation_m`` deviation with ``slots_left`` slots left.

    The UB is at its planned position of slot k = N + 1 - slots_left, moved by
    ``deviation_m`` across its direction of travel, with the energy the plan stored by then.
    """
    from uavbc_ros.core.planning.replanning import replan
    sc = Scenario.from_config(cfg)
    n = sc.num_slots
    k = max(1, min(n - 1, n + 1 - slots_left))
    q = previous.q_xy_m
    heading = q[min(k + 1, n)] - q[k - 1]
    norm = float(np.linalg.norm(heading))
    across = np.array([-heading[1], heading[0]]) / norm if norm > 1e-9 else np.array([0., 1.])
    position = q[k] + deviation_m * across
    energy_j = float(energy_margin_j(sc, q, previous.tau)[k - 1])
    walls = []
    results = []
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        res = replan(cfg, previous, k, position, energy_j, planner=planner)
        walls.append(time.perf_counter() - t0)
        results.append(res)
    first, rest = results[0], results[1:]
    return {
        'slot_index': k, 'slots_left': n + 1 - k, 'deviation_m': deviation_m,
        'position_xy_m': [float(v) for v in position], 'energy_j': energy_j,
        'first_wall_s': walls[0], 'first_solve_time_s': first.solve_time_s,
        'median_wall_s': _median(walls[1:]),
        'median_solve_time_s': _median([r.solve_time_s for r in rest]),
        'iterations': rest[-1].iterations if rest else first.iterations,
        'status': (rest[-1] if rest else first).status.value,
        'feasible': bool((rest[-1] if rest else first).feasible),
        'objective_bits_remaining': float((rest[-1] if rest else first).objective_bits),
    }


def peak_rss_mb() -> float:
    """Peak resident memory of this process [MB] (VmHWM; ru_maxrss where /proc is absent).

    ru_maxrss alone is not used on Linux: it survives fork + exec, so a child started by a
    big parent would report the parent's size.
    """
    try:
        for line in Path('/proc/self/status').read_text().splitlines():
            if line.startswith('VmHWM:'):
                return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _child_main() -> None:
    """Child process of the time-versus-N sweep: plan once cold, then ``repeats`` warm."""
    spec = json.loads(sys.argv[1])
    from uavbc_ros.core.planning.planner import plan_mission, Planner
    cfg = Config.from_flat(spec['flat'])
    base_mb = peak_rss_mb()
    planner = Planner()
    t0 = time.perf_counter()
    cold = plan_mission(cfg, planner=planner)
    cold_wall = time.perf_counter() - t0
    warm = [plan_mission(cfg, planner=planner) for _ in range(spec['repeats'])]
    last = warm[-1] if warm else cold
    print(json.dumps({
        'num_slots': cfg.num_slots, 'cold_wall_s': cold_wall,
        'cold_solve_time_s': cold.solve_time_s,
        'warm_solve_time_s': (_median([r.solve_time_s for r in warm]) if warm
                              else cold.solve_time_s),
        'repeats': len(warm),
        'iterations': last.iterations, 'objective_bits': last.objective_bits,
        'status': last.status.value, 'feasible': bool(last.feasible),
        'timings_s': dict(last.timings_s),
        'baseline_rss_mb': base_mb,
        'peak_rss_mb': peak_rss_mb(),
    }))


def measure_at_n(cfg: Config, num_slots: int, repeats: int, memory_cap_mb: float,
                 timeout_s: float) -> dict[str, Any]:
    """Plan with N = ``num_slots`` in a child process; stop it above the memory cap."""
    import psutil
    flat = cfg.flat()
    flat['scenario.duration_s'] = num_slots * cfg.scenario.slot_s
    spec = json.dumps({'flat': flat, 'repeats': repeats})
    code = 'from uavbc_ros.commands.bench import _child_main; _child_main()'
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, '-c', code, spec], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    watcher = psutil.Process(proc.pid)
    peak_mb = 0.0
    reason = ''
    while proc.poll() is None:
        try:
            peak_mb = max(peak_mb, watcher.memory_info().rss / 2.0 ** 20)
        except psutil.Error:
            break
        if peak_mb > memory_cap_mb:
            reason = 'stopped: resident memory above {:g} MB'.format(memory_cap_mb)
        elif time.perf_counter() - t0 > timeout_s:
            reason = 'stopped: longer than {:g} s'.format(timeout_s)
        if reason:
            proc.kill()
            break
        time.sleep(0.05)
    stdout, stderr = proc.communicate()
    if reason or proc.returncode != 0:
        return {'num_slots': num_slots, 'ok': False,
                'error': reason or 'exit {}: {}'.format(proc.returncode,
                                                        stderr.strip().splitlines()[-1:]),
                'peak_rss_mb': peak_mb, 'wall_s': time.perf_counter() - t0}
    out = json.loads(stdout.strip().splitlines()[-1])
    out['ok'] = True
    out['polled_peak_rss_mb'] = peak_mb
    return out


def fit_exponent(ns, times) -> float:
    """Least-squares slope of log(time) against log(N)."""
    pts = [(math.log(n), math.log(t)) for n, t in zip(ns, times) if t > 0]
    if len(pts) < 2:
        return float('nan')
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def _cvxpy_tau_solver(prob, solver: str):
    """P1^tau as a cvxpy LP built once with parameters (DPP); returns a solve callable.

    Scaled like :func:`tau_step.tau_lp` (energies by the largest e_n + c, bits by the
    largest r_n) with stored-energy variables s (two nonzeros per row).
    """
    import cvxpy as cp
    n1 = prob.bits_per_tau.size
    tau = cp.Variable(n1)
    store = cp.Variable(n1)
    r = cp.Parameter(n1)
    ru = cp.Parameter(n1)
    w = cp.Parameter(n1, nonneg=True)
    e = cp.Parameter(n1)
    cap = cp.Parameter()
    cons = [store[0] == e[0] - w[0] * tau[0],
            store[1:] == store[:-1] + e[1:] - cp.multiply(w[1:], tau[1:]),
            store >= 0, tau >= 0, tau <= 1, ru @ tau <= cap]
    problem = cp.Problem(cp.Maximize(r @ tau), cons)
    e_scale = float(np.max(prob.harvest_j + prob.circuit_j))
    b_scale = float(np.max(np.abs(prob.bits_per_tau)))
    r.value = prob.bits_per_tau / b_scale
    ru.value = (prob.bits_per_tau - prob.uplink_bits_per_tau) / b_scale
    w.value = (prob.harvest_j + prob.circuit_j) / e_scale
    ev = prob.harvest_j / e_scale
    ev[0] += prob.initial_j / e_scale
    e.value = ev
    cap.value = prob.cached_bits / b_scale

    def solve():
        problem.solve(solver=getattr(cp, solver))
        if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            raise RuntimeError('{} status {}'.format(solver, problem.status))
        return np.clip(np.asarray(tau.value), 0.0, 1.0)
    return solve


def measure_tau_methods(cfg: Config, plan, repeats: int) -> list[dict[str, Any]]:
    """All tau-step methods on the trajectory and eta of ``plan``."""
    from uavbc_ros.core.planning import tau_step
    from uavbc_ros.core.planning.planner import Planner
    sc = Scenario.from_config(cfg)
    prob = Planner.tau_problem(sc, plan.q_xy_m, plan.eta)
    methods = [
        ('greedy (tau_exact, default)', lambda: tau_step.tau_exact(prob)),
        ('closed form (Theorem 1, eq. 23)',
         lambda: tau_step.tau_closed_form(prob, sc.num_slots, sc.slot_s)),
        ('HiGHS LP (scipy linprog)', lambda: tau_step.tau_lp(prob)),
    ]
    for solver in ('CLARABEL', 'ECOS', 'OSQP'):
        methods.append(('cvxpy LP, ' + solver + ' (built once)',
                        _cvxpy_tau_solver(prob, solver)))
    reference = prob.objective(tau_step.tau_lp(prob))
    rows = []
    for name, func in methods:
        try:
            tau = func()
            times = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                tau = func()
                times.append(time.perf_counter() - t0)
        except _SOLVE_ERRORS as err:   # one failing solver must not stop the bench
            rows.append({'method': name, 'ok': False, 'error': str(err)})
            continue
        rows.append({
            'method': name, 'ok': True, 'median_time_s': _median(times),
            'objective_bits': prob.objective(tau),
            'relative_to_lp': prob.objective(tau) / reference - 1.0 if reference else 0.0,
            'feasible': prob.is_feasible(tau, rel_tol=1e-9),
        })
    return rows


def variant_overrides(cfg: Config) -> list[tuple[str, dict[str, Any]]]:
    """Planner variants to compare: the configured one, then one ``solver.*`` change each.

    Built from the schema (every choice of every string option with choices, every boolean
    flipped), so whatever the planner offers (initial paths, methods, backends, closed
    forms) is covered; plus one thread instead of ``solver.threads``, and the paper's closed
    forms for tau and eta together.
    """
    from uavbc_ros.core.config import SCHEMA
    rows = [('as configured', {})]
    for key, field in SCHEMA.items():
        if not key.startswith('solver.'):
            continue
        current = cfg.get(key)
        if field.kind == 'str' and field.choices:
            alternatives = [c for c in field.choices if c != current]
        elif field.kind == 'bool':
            alternatives = [not current]
        else:
            continue
        for value in alternatives:
            text = str(value).lower() if isinstance(value, bool) else value
            rows.append(('{}={}'.format(key.split('.', 1)[1], text), {key: value}))
    if 'solver.threads' in SCHEMA and cfg.get('solver.threads') != 1:
        rows.append(('threads=1 (portfolio solved serially)', {'solver.threads': 1}))
    if {'solver.tau_method', 'solver.eta_method'} <= set(SCHEMA):
        rows.append(('tau_method=eta_method=closed_form (Theorems 1, 2)',
                     {'solver.tau_method': 'closed_form', 'solver.eta_method': 'closed_form'}))
    return rows


def measure_variants(cfg: Config, planner, repeats: int) -> list[dict[str, Any]]:
    """Full plan for each of :func:`variant_overrides`."""
    rows = []
    for label, overrides in variant_overrides(cfg):
        try:
            res = measure_bcd(cfg.updated(overrides), planner, repeats)
        except _SOLVE_ERRORS as err:   # report and carry on
            rows.append({'variant': label, 'ok': False, 'error': str(err)})
            continue
        res.pop('plan')
        res.update({'variant': label, 'ok': True, 'overrides': overrides})
        rows.append(res)
    return rows


# --- targets and the table ------------------------------------------------------------------
def _verdict(key: str, measured: float | None) -> dict[str, Any]:
    comp, value, unit = TARGETS[key]
    if measured is None or not math.isfinite(measured):
        return {'target': '{} {:g} {}'.format(comp, value, unit).strip(), 'passed': None,
                'measured': measured}
    passed = measured <= value if comp == '<=' else measured >= value
    return {'target': '{} {:g} {}'.format(comp, value, unit).strip(), 'passed': bool(passed),
            'measured': measured}


def build_targets(report: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per target of issue 7, with the measured value and PASS / FAIL / n/a."""
    leh = report['bcd_leh']
    nleh = report['bcd_nleh']
    rows = []

    def add(key, label, measured, note=''):
        row = _verdict(key, measured)
        row.update({'key': key, 'name': label, 'note': note})
        rows.append(row)

    add('bcd_median_s', 'BCD plan LEH N={} (median solve_time_s)'.format(leh['num_slots']),
        leh['median_solve_time_s'])
    add('nleh_over_leh', 'NLEH / LEH median time', nleh['median_solve_time_s']
        / leh['median_solve_time_s'])
    same = report.get('bcd_leh_same_start')
    for ip in report['ipopt']:
        if ip['harvest_model'] != 'linear':
            continue
        label = 'speed-up vs IPOPT ({} form, {})'.format(ip['energy_form'], ip['status'])
        add('speedup_vs_ipopt', label, ip['solve_time_s'] / leh['median_solve_time_s'])
        gap = 100.0 * (leh['objective_bits'] / ip['objective_bits'] - 1.0)
        add('objective_gap_pct', 'BCD objective vs IPOPT ({} form)'.format(ip['energy_form']),
            gap)
        if same:
            # both from the one start IPOPT uses (the rows above: the default multi-start)
            add('speedup_vs_ipopt', 'same start ({}): speed-up vs IPOPT ({} form)'.format(
                report['ipopt_start'], ip['energy_form']),
                ip['solve_time_s'] / same['median_solve_time_s'])
            add('objective_gap_pct', 'same start ({}): BCD objective vs IPOPT ({} form)'
                .format(report['ipopt_start'], ip['energy_form']),
                100.0 * (same['objective_bits'] / ip['objective_bits'] - 1.0))
    rp = report['replan']
    add('replan_s', 'replan, 2 m off, {} slots left, new horizon (wall)'.format(
        rp['slots_left']), rp['first_wall_s'])
    add('replan_s', 'replan, same horizon again (median wall)', rp['median_wall_s'])
    by_n = {row['num_slots']: row for row in report['scaling']['points']}
    at = by_n.get(2000)
    if at is None:
        add('n2000_time_s', 'N=2000 plan (solve_time_s)', None, 'not run (--quick or --max-n)')
    elif not at['ok']:
        add('n2000_time_s', 'N=2000 plan (solve_time_s)', None, at['error'])
    else:
        add('n2000_time_s', 'N=2000 plan, first call in a fresh process',
            at['cold_solve_time_s'])
        if at.get('repeats', 1) > 0:
            add('n2000_time_s', 'N=2000 plan (repeat call, solve_time_s)',
                at['warm_solve_time_s'])
    mem = by_n.get(report['memory_n'])
    add('n2000_peak_mb', 'peak memory at N={} (process RSS)'.format(report['memory_n']),
        mem['peak_rss_mb'] if mem else None,
        '' if report['memory_n'] == 2000 else 'target is for N=2000')
    add('exponent', 'fitted exponent, repeat-call time vs N', report['scaling']['exponent_warm'])
    add('exponent', 'fitted exponent, first call vs N', report['scaling']['exponent_cold'])
    return rows


def format_table(report: dict[str, Any]) -> str:
    """Human-readable tables: targets, then details."""
    lines = ['uavbc bench{}: {} cores, load average {:.2f} (start) {:.2f} (end)'.format(
        ' --quick' if report['quick'] else '', report['machine']['cpu_count'],
        report['machine']['loadavg_start'][0], report['machine']['loadavg_end'][0]), '']
    lines.append('{:<58} {:>12} {:>12}  {}'.format(
        'measurement', 'measured', 'target', 'verdict'))
    for row in report['targets']:
        measured = row['measured']
        text = 'n/a' if measured is None else '{:.4g}'.format(measured)
        verdict = {True: 'PASS', False: 'FAIL', None: 'n/a'}[row['passed']]
        lines.append('{:<58} {:>12} {:>12}  {}{}'.format(
            row['name'][:58], text, row['target'], verdict,
            '  (' + row['note'] + ')' if row['note'] else ''))
    lines += ['', 'objectives: BCD LEH {:.7g} bit, NLEH {:.7g} bit'.format(
        report['bcd_leh']['objective_bits'], report['bcd_nleh']['objective_bits'])]
    same = report.get('bcd_leh_same_start')
    if same:
        lines.append('BCD LEH from {} alone: {:.7g} bit, median {:.4f} s'.format(
            report['ipopt_start'], same['objective_bits'], same['median_solve_time_s']))
    for ip in report['ipopt']:
        lines.append('IPOPT {:<9} {:<10} form from {}: {:.7g} bit in {:.3f} s, {} iterations, '
                     '{}'.format(ip['harvest_model'], ip['energy_form'], ip['start'],
                                 ip['objective_bits'], ip['solve_time_s'], ip['iterations'],
                                 ip['status']))
    for ip in report.get('ipopt_large', []):
        lines.append('IPOPT N={} {:<10} form from {}: {:.7g} bit in {:.3f} s, {} iterations, '
                     '{}'.format(ip['num_slots'], ip['energy_form'], ip['start'],
                                 ip['objective_bits'], ip['solve_time_s'], ip['iterations'],
                                 ip['status']))
    lines += ['', '{:>6} {:>12} {:>12} {:>6} {:>10}  {}'.format(
        'N', 'first [s]', 'warm [s]', 'iter', 'peak MB', 'status')]
    for p in report['scaling']['points']:
        if p['ok']:
            lines.append('{:>6} {:>12.4f} {:>12.4f} {:>6} {:>10.0f}  {}'.format(
                p['num_slots'], p['cold_solve_time_s'], p['warm_solve_time_s'],
                p['iterations'], p['peak_rss_mb'], p['status']))
        else:
            lines.append('{:>6} {:>12} {:>12} {:>6} {:>10.0f}  {}'.format(
                p['num_slots'], '-', '-', '-', p['peak_rss_mb'], p['error']))
    lines += ['', '{:<44} {:>12} {:>14}  {}'.format('tau step (one trajectory)', 'time [s]',
                                                    'obj - LP [rel]', 'feasible')]
    for row in report['tau_methods']:
        if row['ok']:
            lines.append('{:<44} {:>12.2e} {:>14.2e}  {}'.format(
                row['method'], row['median_time_s'], row['relative_to_lp'], row['feasible']))
        else:
            lines.append('{:<44} failed: {}'.format(row['method'], row['error']))
    lines += ['', '{:<50} {:>10} {:>6} {:>14}'.format('BCD variant (LEH)', 'median [s]',
                                                      'iter', 'objective')]
    for row in report['variants']:
        if row['ok']:
            lines.append('{:<50} {:>10.4f} {:>6} {:>14.7g}'.format(
                row['variant'], row['median_solve_time_s'], row['iterations'],
                row['objective_bits']))
        else:
            lines.append('{:<50} failed: {}'.format(row['variant'], row['error']))
    return '\n'.join(lines)


def _md_num(value, fmt='{:.4g}'):
    return 'n/a' if value is None or not math.isfinite(value) else fmt.format(value)


def format_markdown(report: dict[str, Any]) -> str:
    """Render the tables of :func:`format_table` as Markdown."""
    m = report['machine']
    out = ['Measured by `uavbc bench{}` on {} cores (Python {}, CasADi {}, cvxpy {}; step '
           'solver {}); load average {:.2f} at the start and {:.2f} at the end; bench wall '
           'time {:.0f} s.'
           .format(' --quick' if report['quick'] else '', m['cpu_count'], m['python'],
                   m['casadi'], m['cvxpy'], m.get('step_solver', 'not recorded'),
                   m['loadavg_start'][0], m['loadavg_end'][0],
                   report.get('bench_wall_s', float('nan'))),
           '']
    code = report.get('code') or {}
    if code.get('git_head'):
        out[-1:] = ['Code: commit `{}`{}.'.format(
            code['git_head'][:12], ' with local changes to ' + ', '.join(code['modified'])
            if code.get('modified') else ''), '']
    out += ['| measurement | measured | target | verdict |', '|---|---:|---:|---|']
    for row in report['targets']:
        verdict = {True: 'PASS', False: 'FAIL', None: 'n/a'}[row['passed']]
        out.append('| {} | {} | {} | {}{} |'.format(
            row['name'], _md_num(row['measured']), row['target'], verdict,
            ' ({})'.format(row['note']) if row['note'] else ''))
    out += ['', '| solver | form | start | objective [bit] | time [s] | iterations | status |',
            '|---|---|---|---:|---:|---:|---|']
    out.append('| BCD LEH N={} | median of {} | {} | {:.7g} | {:.4f} | {} | {} |'.format(
        report['bcd_leh']['num_slots'], report['repeats'],
        report['config']['solver']['initial_trajectory'], report['bcd_leh']['objective_bits'],
        report['bcd_leh']['median_solve_time_s'], report['bcd_leh']['iterations'],
        report['bcd_leh']['status']))
    out.append('| BCD NLEH N={} | median of {} | {} | {:.7g} | {:.4f} | {} | {} |'.format(
        report['bcd_nleh']['num_slots'], report['repeats'],
        report['config']['solver']['initial_trajectory'],
        report['bcd_nleh']['objective_bits'], report['bcd_nleh']['median_solve_time_s'],
        report['bcd_nleh']['iterations'], report['bcd_nleh']['status']))
    same = report.get('bcd_leh_same_start')
    if same:
        out.append('| BCD LEH N={} | median of {} | {} | {:.7g} | {:.4f} | {} | {} |'.format(
            same['num_slots'], report['repeats'], report['ipopt_start'],
            same['objective_bits'], same['median_solve_time_s'], same['iterations'],
            same['status']))
    for ip in report['ipopt'] + report.get('ipopt_large', []):
        out.append('| IPOPT {} N={} | {} | {} | {:.7g} | {:.3f} | {} | {} |'.format(
            'LEH' if ip['harvest_model'] == 'linear' else 'NLEH', ip['num_slots'],
            ip['energy_form'], ip['start'], ip['objective_bits'], ip['solve_time_s'],
            ip['iterations'], ip['status']))
    out += ['', '| N | first call [s] | repeat call [s] | of which trajectory / joint steps [s] '
            '| of which tau, eta, line search [s] | iterations | peak RSS [MB] | status |',
            '|---:|---:|---:|---:|---:|---:|---:|---|']
    for p in report['scaling']['points']:
        if p['ok']:
            t = p.get('timings_s', {})
            out.append('| {} | {:.4f} | {:.4f} | {} | {} | {} | {:.0f} | {} |'.format(
                p['num_slots'], p['cold_solve_time_s'], p['warm_solve_time_s'],
                _md_num(t.get('trajectory_s'), '{:.4f}'), _md_num(t.get('tau_eta_s'),
                                                                  '{:.4f}'),
                p['iterations'], p['peak_rss_mb'], p['status']))
        else:
            out.append('| {} | - | - | - | - | - | {:.0f} | {} |'.format(
                p['num_slots'], p['peak_rss_mb'], p['error']))
    out += ['', 'Fitted exponent (log-log least squares) over all N: repeat call {}, first '
            'call {}; over N >= 1000 only: {}.'.format(
                _md_num(report['scaling']['exponent_warm'], '{:.2f}'),
                _md_num(report['scaling']['exponent_cold'], '{:.2f}'),
                _md_num(report['scaling'].get('exponent_large_n', float('nan')), '{:.2f}'))]
    out += ['', '| tau step on the converged trajectory | time [s] | objective - LP (relative) '
            '| feasible |', '|---|---:|---:|---|']
    for row in report['tau_methods']:
        if row['ok']:
            out.append('| {} | {:.2e} | {:.1e} | {} |'.format(
                row['method'], row['median_time_s'], row['relative_to_lp'], row['feasible']))
        else:
            out.append('| {} | failed: {} | | |'.format(row['method'], row['error']))
    if report['variants']:
        out += ['', '| BCD variant (LEH, N={}) | median [s] | iterations | objective [bit] |'
                .format(report['bcd_leh']['num_slots']), '|---|---:|---:|---:|']
        for row in report['variants']:
            if row['ok']:
                out.append('| {} | {:.4f} | {} | {:.7g} |'.format(
                    row['variant'], row['median_solve_time_s'], row['iterations'],
                    row['objective_bits']))
            else:
                out.append('| {} | failed: {} | | |'.format(row['variant'], row['error']))
    return '\n'.join(out) + '\n'


def write_plot(report: dict[str, Any], path: Path) -> None:
    """Log-log plot of plan time against N, with the fit and the N=2000 target."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    pts = [p for p in report['scaling']['points'] if p['ok']]
    ns = np.array([p['num_slots'] for p in pts], dtype=float)
    fig, ax = plt.subplots(figsize=(8.6, 4.4))
    if pts:
        warm = np.array([p['warm_solve_time_s'] for p in pts])
        cold = np.array([p['cold_solve_time_s'] for p in pts])
        ax.loglog(ns, warm, 'o-', label='BCD plan, repeat call')
        ax.loglog(ns, cold, 's--', label='BCD plan, first call in a fresh process')
        k = report['scaling']['exponent_warm']
        if math.isfinite(k):
            c = np.exp(np.mean(np.log(warm) - k * np.log(ns)))
            grid = np.geomspace(ns.min(), ns.max(), 50)
            ax.loglog(grid, c * grid ** k, ':', color='grey',
                      label='fit: time ~ N^{:.2f}'.format(k))
    for form, marker in (('state', 'x'), ('cumulative', '+')):
        rows = [ip for ip in report['ipopt'] + report.get('ipopt_large', [])
                if ip['harvest_model'] == 'linear' and ip['energy_form'] == form]
        if rows:
            ax.loglog([ip['num_slots'] for ip in rows], [ip['solve_time_s'] for ip in rows],
                      marker, markersize=10, linestyle='none',
                      label='IPOPT full P1 ({} form)'.format(form))
    ax.loglog([2000], [1.5], 'r*', markersize=12, label='target: N=2000 in 1.5 s')
    ax.loglog([200], [0.07], 'g*', markersize=12, label='target: N=200 in 0.07 s')
    ax.set_xlabel('number of slots N')
    ax.set_ylabel('plan time [s]')
    ax.set_title('uavbc bench: plan time vs N (default scenario, LEH)')
    ax.grid(True, which='both', alpha=0.3)
    # outside the axes: inside, it hid a target or an IPOPT point wherever it went
    ax.legend(fontsize=8, loc='upper left', bbox_to_anchor=(1.02, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _json_ready(value):
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items() if k != 'plan'}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def code_version() -> dict[str, Any]:
    """Where the measured package was imported from, its git commit and local changes.

    The work tree may change while a long bench runs (each time-versus-N process imports
    it afresh); run from a snapshot (``git archive`` + ``PYTHONPATH``) for a clean record.
    """
    import uavbc_ros
    package_dir = Path(uavbc_ros.__file__).resolve().parent
    info: dict[str, Any] = {'package_dir': str(package_dir), 'git_head': None,
                            'modified': None}
    try:
        head = subprocess.run(['git', '-C', str(package_dir), 'rev-parse', 'HEAD'],
                              capture_output=True, text=True, timeout=10)
        if head.returncode == 0:
            info['git_head'] = head.stdout.strip()
            status = subprocess.run(['git', '-C', str(package_dir), 'status', '--porcelain',
                                     '--', '.'], capture_output=True, text=True, timeout=10)
            info['modified'] = [line[3:] for line in status.stdout.splitlines()
                                if line[:2].strip() and not line.startswith('??')]
    except (OSError, subprocess.SubprocessError):
        pass
    return info


def collect(cfg: Config, quick: bool, repeats: int | None = None,
            ipopt_cap_s: float | None = None, memory_cap_mb: float = 6000.0,
            max_n: int | None = None, n_timeout_s: float = 600.0, log=print
            ) -> dict[str, Any]:
    """Run every measurement and return the report dictionary (see module docstring)."""
    import casadi
    import cvxpy
    from uavbc_ros.core.planning.planner import Planner
    mode = dict(QUICK if quick else FULL)
    repeats = mode['repeats'] if repeats is None else max(1, repeats)
    cap = mode['ipopt_cap_s'] if ipopt_cap_s is None else ipopt_cap_s
    ns = [n for n in mode['ns'] if max_n is None or n <= max_n]
    report: dict[str, Any] = {
        'quick': quick, 'repeats': repeats,
        'machine': {'cpu_count': os.cpu_count(), 'loadavg_start': list(os.getloadavg()),
                    'python': platform.python_version(), 'platform': platform.platform(),
                    'casadi': casadi.__version__, 'cvxpy': cvxpy.__version__,
                    'step_solver': describe_backend(cfg.solver.backend)},
        'config': cfg.nested(),
        'code': code_version(),
    }
    planner = Planner()
    leh_cfg = cfg.updated({'harvest.model': 'linear'})
    log('BCD LEH ...')
    leh = measure_bcd(leh_cfg, planner, repeats)
    log('BCD NLEH ...')
    nleh = measure_bcd(cfg.updated({'harvest.model': 'nonlinear'}), planner, repeats)
    report['bcd_leh'] = leh
    report['bcd_nleh'] = nleh
    # IPOPT starts from the BCD's initial path when that is a single path, else the line
    start = leh_cfg.solver.initial_trajectory
    start = start if start in ('straight', 'via_midpoint') else 'straight'
    report['ipopt_start'] = start
    # the BCD from that same single start too (the default plan is a multi-start portfolio)
    report['bcd_leh_same_start'] = None
    if leh_cfg.solver.initial_trajectory != start:
        log('BCD LEH from the start IPOPT uses ({}) ...'.format(start))
        report['bcd_leh_same_start'] = measure_bcd(
            leh_cfg.updated({'solver.initial_trajectory': start}), planner, repeats)
    forms = ['state'] + (['cumulative'] if mode['literal_ipopt'] else [])
    report['ipopt'] = []
    for form in forms:
        log('IPOPT ({} form, cap {:g} s) ...'.format(form, cap))
        row = measure_ipopt(leh_cfg, start, cap, form)
        row['harvest_model'] = 'linear'
        report['ipopt'].append(row)
    log('IPOPT NLEH (state form) ...')
    row = measure_ipopt(cfg.updated({'harvest.model': 'nonlinear'}), start, cap, 'state')
    row['harvest_model'] = 'nonlinear'
    report['ipopt'].append(row)
    log('replan ...')
    report['replan'] = measure_replan(leh_cfg, planner, leh['plan'], repeats)
    log('tau-step methods ...')
    report['tau_methods'] = measure_tau_methods(leh_cfg, leh['plan'], repeats)
    report['variants'] = []
    if mode['variants']:
        log('BCD variants ...')
        report['variants'] = measure_variants(leh_cfg, planner, max(1, repeats // 7))
    points = []
    for n in ns:
        if points and not points[-1]['ok']:
            points.append({'num_slots': n, 'ok': False, 'peak_rss_mb': 0.0,
                           'error': 'skipped: N = {} failed'.format(points[-1]['num_slots'])})
            continue
        log('time vs N: N = {} ...'.format(n))
        reps = mode['scaling_repeats'] if n <= 500 else (1 if n <= 1000 else 0)
        points.append(measure_at_n(leh_cfg, n, reps, memory_cap_mb, n_timeout_s))
    if mode['literal_ipopt'] and max(ns, default=0) >= 500:
        log('IPOPT at N = 500 (state form) ...')
        big = leh_cfg.updated({'scenario.duration_s': 500 * leh_cfg.scenario.slot_s})
        row = measure_ipopt(big, start, cap, 'state')
        row['harvest_model'] = 'linear'
        report['ipopt_large'] = [row]
    ok = [p for p in points if p['ok']]
    report['scaling'] = {
        'points': points,
        'exponent_warm': fit_exponent([p['num_slots'] for p in ok],
                                      [p['warm_solve_time_s'] for p in ok]),
        'exponent_cold': fit_exponent([p['num_slots'] for p in ok],
                                      [p['cold_solve_time_s'] for p in ok]),
        # the slope over long missions alone (N >= 1000), where fixed costs matter least
        'exponent_large_n': fit_exponent([p['num_slots'] for p in ok if p['num_slots'] >= 1000],
                                         [p['warm_solve_time_s'] for p in ok
                                          if p['num_slots'] >= 1000]),
    }
    report['memory_n'] = mode['memory_n'] if mode['memory_n'] in ns else (ns[-1] if ns else 0)
    report['machine']['loadavg_end'] = list(os.getloadavg())
    report['code_end'] = code_version()
    report['targets'] = build_targets(report)
    report['ok'] = bool(leh['feasible'] and nleh['feasible'] and report['replan']['feasible']
                        and all(p['ok'] for p in points))
    return report


def run(args: argparse.Namespace) -> int:
    """Measure, print the table, write JSON / PNG; return the exit status."""
    try:
        cfg = config_from_args(args)
    except ConfigError as err:
        return fail(err, EXIT_USAGE)
    for name in ('out', 'plot', 'markdown'):
        value = getattr(args, name)
        if value and not Path(value).resolve().parent.is_dir():
            return fail('--{}: directory {} does not exist'.format(
                name, Path(value).resolve().parent), EXIT_USAGE)
    if args.repeats is not None and args.repeats < 1:
        return fail('--repeats must be >= 1, got {}'.format(args.repeats), EXIT_USAGE)
    for name in ('memory_cap_mb', 'n_timeout'):
        if not getattr(args, name) > 0:
            return fail('--{} must be > 0, got {}'.format(name.replace('_', '-'),
                                                          getattr(args, name)), EXIT_USAGE)
    if args.ipopt_time_cap is not None and not args.ipopt_time_cap > 0:
        return fail('--ipopt-time-cap must be > 0, got {}'.format(args.ipopt_time_cap),
                    EXIT_USAGE)

    if args.fleet:
        from uavbc_ros.commands.bench_fleet import main as fleet_main
        fleet_main(['--png', args.plot] if args.plot else [])
        return EXIT_OK

    def log(message):
        print('  ' + message, file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    report = collect(cfg, args.quick, args.repeats, args.ipopt_time_cap, args.memory_cap_mb,
                     args.max_n, args.n_timeout, log=log)
    report['bench_wall_s'] = time.perf_counter() - t0
    print(format_table(report))
    print('\nbench wall time {:.1f} s'.format(report['bench_wall_s']))
    if args.out:
        Path(args.out).write_text(json.dumps(_json_ready(report), indent=1) + '\n')
    if args.plot:
        write_plot(report, Path(args.plot))
    if args.markdown:
        Path(args.markdown).write_text(format_markdown(report))
    return EXIT_OK if report['ok'] else EXIT_FAILED
