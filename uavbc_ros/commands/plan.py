"""``uavbc plan``: plan a mission (Algorithm 1 or 2, or a benchmark scheme) offline.

Exit status: 0 when the plan meets every true constraint, 2 for invalid input (the message
names the key or file), 3 when the problem is infeasible (the message contains the word
"infeasible" and the best achievable value), 1 on a solver failure.

The solver stack (numpy, scipy, Clarabel, the compiled step solver) is imported by
:func:`run`, not by this module, so ``uavbc plan --help`` answers at once.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys

from uavbc_ros.commands.common import (add_config_arguments, collected_warnings,
                                       config_from_args, ConfigError, fail, output_path_error)
from uavbc_ros.core.planning.schemes import SCHEMES

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INFEASIBLE = 0, 1, 2, 3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the options of ``uavbc plan``."""
    add_config_arguments(parser)
    parser.add_argument('--scheme', choices=SCHEMES, default='proposed',
                        help='proposed BCD (default) or a benchmark of Table II')
    parser.add_argument('--out', metavar='FILE',
                        help='write the plan as JSON (schema_version, positions, tau, eta, '
                             'per-slot energy, rate and bits, constraint verdicts)')


def summary_lines(result, cfg) -> list[str]:
    """Short human summary of a plan."""
    from uavbc_ros.core.solvers.slot_ipm import describe_backend
    model = 'LEH (P1, Algorithm 1)' if cfg.harvest.model == 'linear' else \
        'NLEH (P2, Algorithm 2)'
    lines = [
        'uavbc plan: scheme {} with {}, N = {} slots of {:g} s'.format(
            result.scheme, model, cfg.num_slots, cfg.scenario.slot_s),
        '  status          {}'.format(result.status.value),
        '  delivered bits  {:.6g} bit (objective P1:a)'.format(result.objective_bits),
        '  served bits     {:.6g} bit (delivered + sigma S)'.format(result.served_bits),
        '  iterations      {}   solve time {:.3f} s'.format(
            result.iterations, result.solve_time_s),
        '  step solver     ' + describe_backend(cfg.solver.backend),
        '  constraints     ' + ', '.join('{} {}'.format(name, 'ok' if c.holds else 'VIOLATED')
                                         for name, c in result.evaluation.constraints.items()),
    ]
    if result.message:
        lines.insert(2, '  note            ' + result.message)
    return lines


def run(args: argparse.Namespace) -> int:
    """Plan, print the summary, write JSON; return the exit status."""
    from uavbc_ros.core.planning.planner import plan_mission
    from uavbc_ros.core.planning.result import PlanStatus
    from uavbc_ros.core.errors import SubproblemError

    try:
        cfg = config_from_args(args)
    except ConfigError as err:
        return fail(err, EXIT_USAGE)
    bad_output = output_path_error(files={'--out': args.out})
    if bad_output:
        return fail(bad_output, EXIT_USAGE)
    out = Path(args.out) if args.out else None
    if cfg.fleet.size > 1:
        return run_fleet(args, cfg, out)
    from uavbc_ros.core.fleet import FleetScenario
    try:
        one = FleetScenario.from_config(cfg).ubs[0]    # checks the fleet.* lists of K = 1
    except ConfigError as err:
        return fail(err, EXIT_USAGE)
    given = cfg.fleet.start_xy_m or cfg.fleet.end_xy_m or cfg.fleet.cache_sigma
    try:
        with collected_warnings() as solver_warnings:   # one line each, not stderr text
            if given:      # K = 1 at the fleet's own start / end / cache share
                from uavbc_ros.core.planner import Planner, SolverOptions
                result = Planner().plan(one, args.scheme, SolverOptions.from_config(cfg))
            else:
                result = plan_mission(cfg, args.scheme)
    except SubproblemError as err:   # a subproblem no backend could solve: no plan at all
        return fail('solver failure: {}'.format(err), EXIT_FAILED)
    except ConfigError as err:       # a solver.time_limit_s that cannot be held at this N
        return fail(err, EXIT_USAGE)
    return _report(result, cfg, out, summary_lines(result, cfg), solver_warnings,
                   solver_error=result.status == PlanStatus.SOLVER_ERROR)


def _report(result, cfg, out: Path | None, lines: list[str], solver_warnings,
            solver_error: bool = False) -> int:
    """Print the summary and the warnings, write the JSON to ``out``; the exit status.

    One line on stderr, after the JSON is written: EXIT_FAILED for ``solver_error``,
    EXIT_INFEASIBLE for a plan that violates a true constraint; EXIT_USAGE when ``out``
    cannot be written.
    """
    print('\n'.join(lines))
    for line in solver_warnings:
        print('  warning         ' + line)
    if out is not None:
        data = result.to_json_dict()
        data['config'] = cfg.nested()
        data['warnings'] = list(solver_warnings)
        try:
            out.write_text(json.dumps(data, indent=1) + '\n')
        except OSError as err:
            return fail('--out: cannot write {}: {}'.format(out, err.strerror), EXIT_USAGE)
        print('  plan written to {}'.format(out))
    if solver_error:
        return fail('solver failure: ' + result.message, EXIT_FAILED)
    if not result.feasible:
        msg = result.message if 'infeasible' in result.message else \
            'infeasible: ' + result.message
        print('uavbc: ' + msg, file=sys.stderr)
        return EXIT_INFEASIBLE
    return EXIT_OK


def fleet_summary_lines(result, cfg) -> list[str]:
    """Short human summary of a fleet plan: the fleet, each UB, the benchmarks."""
    ev = result.evaluation
    lines = [
        'uavbc plan: fleet of K = {} UBs, N = {} slots of {:g} s'.format(
            result.scenario.size, cfg.num_slots, cfg.scenario.slot_s),
        '  status          {}'.format(result.status.value),
        '  delivered bits  {:.6g} bit (fleet, sum over UBs)'.format(result.objective_bits),
        '  served bits     {:.6g} bit (delivered + sum of sigma_k S)'.format(
            result.served_bits),
        '  separation      closest {:.4g} m (fleet.min_separation_m = {:g} m)'.format(
            ev.min_separation_m, result.scenario.min_separation_m),
        '  iterations      {}   solve time {:.3f} s'.format(
            result.iterations, result.solve_time_s),
        '  constraints     ' + ', '.join('{} {}'.format(name, 'ok' if c.holds else 'VIOLATED')
                                         for name, c in ev.constraints.items()),
    ]
    for k, plan in enumerate(result.plans):
        failed = plan.evaluation.failed()
        lines.append('  ub{}             {:.6g} bit, tau sum {:.4g}, constraints {}'.format(
            k, plan.objective_bits, float(plan.tau.sum()),
            'ok' if not failed else 'VIOLATED: ' + ', '.join(failed)))
    for name, bench in result.benchmarks.items():
        lines.append('  benchmark       {} {:.6g} bit{}'.format(
            name, bench['objective_bits'], '' if bench['feasible'] else
            ' (violates {})'.format(', '.join(bench.get('failed', [])) or 'constraints')))
    if result.message:
        lines.insert(2, '  note            ' + result.message)
    return lines


def run_fleet(args: argparse.Namespace, cfg, out: Path | None) -> int:
    """``uavbc plan`` for ``fleet.size`` > 1: plan the fleet with its benchmarks."""
    from uavbc_ros.core.errors import SubproblemError
    from uavbc_ros.core.fleet import plan_fleet

    if args.scheme != 'proposed':
        return fail('--scheme {} is for one UB; fleet.size > 1 plans the proposed scheme '
                    'with its fleet benchmarks'.format(args.scheme), EXIT_USAGE)
    try:
        with collected_warnings() as solver_warnings:
            result = plan_fleet(cfg, benchmarks=True)
    except SubproblemError as err:
        return fail('solver failure: {}'.format(err), EXIT_FAILED)
    except ConfigError as err:
        return fail(err, EXIT_USAGE)
    return _report(result, cfg, out, fleet_summary_lines(result, cfg), solver_warnings)
