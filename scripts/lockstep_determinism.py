#!/usr/bin/env python3
"""Measure how repeatable ``uavbc mission`` is: delivered bits across reruns, speeds and load.

Runs the default mission (``channel.fading=none``; ``--duration`` overrides
``scenario.duration_s``, default the config's 100 s = 200 slots) several times with
``uavbc mission --summary-json`` and prints, per case, the delivered bits, their spread
(max - min, relative to the mean), delivered - as_flown, the wall time (and its maximum),
the start-up wall time, the CPU time of the mission's processes (user + system, the runner
and its nodes) and the load average when each mission ended.  Cases:

* ``reruns``: ``--runs`` missions at the first of ``--speeds`` (lockstep);
* ``speeds``: one lockstep mission per entry of ``--speeds`` (``max`` allowed);
* ``busy``: ``--busy-runs`` (default ``--runs``) lockstep missions with ``--busy``
  busy-loop processes running;
* ``free``: with ``--free``, ``--runs`` missions with ``--no-lockstep`` at ``--free-speed``,
  the free-running clock, for the before/after comparison;
* ``before``: ``--runs`` lockstep missions at the first of ``--speeds`` run by the code of
  another checkout (``--before-tree DIR``, put first on PYTHONPATH), for example the
  commit before a change, side by side with ``reruns`` in the same run.

Each case runs in the order given by ``--cases``.  The last lines give the range of the
``--speed max`` wall times over all cases and the spread of the lockstep missions of all
cases together.  ``--json FILE`` writes every summary.
Missions are run one at a time on the domain of ``--domain-id`` (default $ROS_DOMAIN_ID).

    python scripts/lockstep_determinism.py --cases reruns speeds busy free --runs 5
    (then --speeds max 4 20 1 for the speed case, --json FILE to keep the summaries)
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import resource
import subprocess
import sys
import tempfile
import time

BIN = Path(sys.executable).parent
BUSY_LOOP = 'while True:\n    pass\n'


def mission(args, extra: list[str], tree: Path | None = None) -> dict:
    """Run one mission; return its summary (with the exit status and the case options).

    ``tree``: a checkout whose ``uavbc_ros`` the mission runs (first on PYTHONPATH).
    """
    with tempfile.TemporaryDirectory(prefix='uavbc_determinism_') as tmp:
        out = Path(tmp) / 'summary.json'
        cmd = [str(BIN / 'uavbc'), 'mission', '--set', 'channel.fading=none', '--quiet',
               '--summary-json', str(out)]
        if args.duration is not None:
            cmd += ['--set', 'scenario.duration_s={:g}'.format(args.duration)]
        if args.domain_id is not None:
            cmd += ['--domain-id', str(args.domain_id)]
        cmd += extra
        env = dict(os.environ)
        if tree is not None:
            env['PYTHONPATH'] = os.pathsep.join(
                [str(tree)] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
        wall0 = time.monotonic()
        cpu0 = _children_cpu_s()
        done = subprocess.run(cmd, capture_output=True, text=True, env=env)
        cpu = _children_cpu_s() - cpu0
        data = json.loads(out.read_text()) if out.exists() else {}
        data['exit_code'] = done.returncode
        data['runner_wall_s'] = time.monotonic() - wall0
        data['cpu_s'] = cpu
        data['load_average'] = os.getloadavg()[0] if hasattr(os, 'getloadavg') else None
        data['options'] = extra
        if done.returncode != 0:
            text = done.stderr.strip()[-300:]
            print('  mission {} failed ({}): {}'.format(' '.join(extra), done.returncode, text),
                  file=sys.stderr)
        return data


def _children_cpu_s() -> float:
    """User + system CPU time of the waited-for children (and theirs) so far [s]."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def describe(name: str, runs: list[dict]) -> dict:
    """Spread of the delivered bits of ``runs`` and their timings."""
    ok = [r for r in runs if r.get('exit_code') == 0 and r.get('delivered_bits') is not None]
    bits = [r['delivered_bits'] for r in ok]
    out = {'case': name, 'runs': len(runs), 'ok': len(ok)}
    if bits:
        mean = sum(bits) / len(bits)
        planned = ok[0]['planned_bits']
        out.update({
            'delivered_min_bits': min(bits), 'delivered_max_bits': max(bits),
            'spread_rel': (max(bits) - min(bits)) / mean,
            'gap_to_planned_percent': [100.0 * (b - planned) / planned for b in bits],
            'delivered_minus_as_flown_percent': [r.get('as_flown_gap_percent') for r in ok],
            'wall_s': [round(r['wall_time_s'], 2) for r in ok],
            'wall_max_s': round(max(r['wall_time_s'] for r in ok), 2),
            'startup_wall_s': [r.get('startup_wall_s') for r in ok],
            'step_wall_ms': [r.get('lockstep_step_wall_ms') for r in ok],
            'steps': [r.get('lockstep_steps') for r in ok],
            'replans': [r.get('replans') for r in ok],
            'load_average': [r.get('load_average') for r in ok],
            'cpu_s': [r.get('cpu_s') for r in ok],
            'options': [' '.join(r['options']) for r in ok],
        })
    return out


def print_case(result: dict) -> None:
    """One block of text per case."""
    print('{case}: {ok}/{runs} missions'.format(**result))
    if 'spread_rel' not in result:
        return
    print('  delivered bits   min {:.9g}  max {:.9g}  spread {:.3g} (relative)'.format(
        result['delivered_min_bits'], result['delivered_max_bits'], result['spread_rel']))
    print('  gap to planned   ' + ', '.join('{:+.3f} %'.format(g)
                                            for g in result['gap_to_planned_percent']))
    print('  delivered - as flown  ' + ', '.join(
        'n/a' if g is None else '{:+.2g} %'.format(g)
        for g in result['delivered_minus_as_flown_percent']))
    print('  wall             ' + ', '.join('{:.1f} s'.format(w) for w in result['wall_s'])
          + '  (max {:.1f} s)'.format(result['wall_max_s']))
    startup = [s for s in result['startup_wall_s'] if s is not None]
    if startup:
        print('  start-up wall    ' + ', '.join('{:.1f} s'.format(s) for s in startup))
    steps = [s for s in result['step_wall_ms'] if s is not None]
    if steps:
        print('  step wall time   ' + ', '.join('{:.2f} ms'.format(s) for s in steps))
    print('  replans          ' + ', '.join(str(n) for n in result['replans']))
    print('  load average     ' + ', '.join('n/a' if a is None else '{:.1f}'.format(a)
                                            for a in result['load_average']))
    print('  CPU time         ' + ', '.join('{:.1f} s'.format(c) for c in result['cpu_s']))
    print('  options          ' + ' | '.join(result['options']), flush=True)


def main(argv=None) -> int:
    """Run the cases; exit 0 when every mission completed."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--cases', nargs='+', default=['reruns', 'speeds', 'busy'],
                        choices=['reruns', 'speeds', 'busy', 'free', 'before'])
    parser.add_argument('--runs', type=int, default=5)
    parser.add_argument('--speeds', nargs='+', default=['max', '4', '20'])
    parser.add_argument('--busy', type=int, default=2, help='busy-loop processes (busy case)')
    parser.add_argument('--busy-runs', type=int, default=None,
                        help='missions of the busy case (default --runs)')
    parser.add_argument('--free', action='store_true', help='also run the free case')
    parser.add_argument('--free-speed', default='10')
    parser.add_argument('--duration', type=float, default=None,
                        help='scenario.duration_s (default: the configuration, 100 s)')
    parser.add_argument('--domain-id', type=int, default=None)
    parser.add_argument('--json', type=Path, default=None)
    parser.add_argument('--before-tree', type=Path, default=None,
                        help='checkout whose code the before case runs')
    args = parser.parse_args(argv)
    if 'before' in args.cases and args.before_tree is None:
        parser.error('the before case needs --before-tree DIR')
    cases = list(args.cases) + (['free'] if args.free and 'free' not in args.cases else [])
    results, summaries = [], {}
    for case in cases:
        runs: list[dict] = []
        busy: list[subprocess.Popen] = []
        try:
            if case == 'reruns':
                runs = [mission(args, ['--speed', args.speeds[0]]) for _ in range(args.runs)]
            elif case == 'speeds':
                runs = [mission(args, ['--speed', s]) for s in args.speeds]
            elif case == 'busy':
                busy = [subprocess.Popen([sys.executable, '-c', BUSY_LOOP])
                        for _ in range(args.busy)]
                runs = [mission(args, ['--speed', args.speeds[0]])
                        for _ in range(args.busy_runs or args.runs)]
            elif case == 'before':
                runs = [mission(args, ['--speed', args.speeds[0]], args.before_tree.resolve())
                        for _ in range(args.runs)]
            elif case == 'free':
                runs = [mission(args, ['--no-lockstep', '--speed', args.free_speed])
                        for _ in range(args.runs)]
        finally:
            for proc in busy:
                proc.kill()
                proc.wait()
        result = describe(case, runs)
        print_case(result)
        results.append(result)
        summaries[case] = runs
    fastest = [r for case, runs in summaries.items() for r in runs
               if case != 'before' and r.get('exit_code') == 0 and r.get('speed') == 'max']
    if fastest:
        walls = [r['wall_time_s'] for r in fastest]
        print('--speed max wall time: {:.1f} .. {:.1f} s over {} missions (max {:.1f} s)'.format(
            min(walls), max(walls), len(walls), max(walls)))
    every = [r['delivered_bits'] for case, runs in summaries.items() for r in runs
             if case != 'before' and r.get('exit_code') == 0
             and r.get('delivered_bits') is not None and r.get('lockstep')]
    if every:
        mean = sum(every) / len(every)
        print('lockstep, all cases: {} missions, delivered spread {:.3g} (relative)'.format(
            len(every), (max(every) - min(every)) / mean))
    if args.json is not None:
        args.json.write_text(json.dumps({'results': results, 'summaries': summaries},
                                        indent=2, sort_keys=True) + '\n')
    return 0 if all(r['ok'] == r['runs'] for r in results) else 1


if __name__ == '__main__':
    raise SystemExit(main())
