#!/usr/bin/env python3
"""Print the figures of the acceleration limit (docs/model.md D11, docs/performance.md).

A measurement script, not a test.  For the default scenario and each a_max of
``--accel`` (m/s^2; 0 is the paper's unlimited problem) it prints

* the plan: planned bits (P1:a), status, the median wall time of ``--runs`` plans in this
  process (after one warm-up plan, so imports and the first solver builds are not
  counted) and the plan's largest |q_{n+1} - 2 q_n + q_{n-1}| / delta_t^2;
* a mission (``uavbc mission --speed max``, lockstep: the figures do not depend on machine
  load) in which ``vehicle_sim`` has the same limit (``vehicle.max_accel_mps2``; 5 m/s^2,
  its default, for a_max = 0): largest and mean deviation from the plan, replans, planned
  and delivered bits and their gap.  The goal for a_max > 0: deviation < 0.5 m, delivered
  within 1 % of the plan.

    .venv/bin/python scripts/accel_figures.py --accel 0 1 2 5 --domain-id 85

``--no-mission`` prints the plans only.
"""

import argparse
import json
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from uavbc_ros.core.config import load_config  # noqa: E402
from uavbc_ros.core.model.acceleration import peak_accel_mps2  # noqa: E402
from uavbc_ros.core.planning.planner import plan_mission, Planner  # noqa: E402

DEFAULT_VEHICLE_ACCEL_MPS2 = 5.0


def plan_figures(a_max: float, runs: int, planner: Planner) -> dict:
    """Plan the default scenario with ``a_max``; bits, status, median time, peak accel."""
    cfg = load_config(REPO / 'config' / 'default.yaml',
                      overrides={'scenario.max_accel_mps2': a_max})
    plan_mission(cfg, planner=planner)                         # warm-up
    times, result = [], None
    for _ in range(runs):
        start = time.perf_counter()
        result = plan_mission(cfg, planner=planner)
        times.append(time.perf_counter() - start)
    return {'planned_bits': result.evaluation.objective_bits,
            'status': result.status.value, 'plan_time_s': statistics.median(times),
            'peak_accel_mps2': peak_accel_mps2(result.scenario, result.q_xy_m),
            'feasible': result.evaluation.feasible}


def mission_figures(a_max: float, domain_id: int | None) -> dict:
    """Fly the default mission with ``a_max`` in the planner and in vehicle_sim."""
    vehicle = a_max if a_max > 0.0 else DEFAULT_VEHICLE_ACCEL_MPS2
    with tempfile.TemporaryDirectory() as tmp:
        summary = Path(tmp) / 'summary.json'
        cmd = [sys.executable, '-m', 'uavbc_ros.cli', 'mission', '--speed', 'max', '--quiet',
               '--set', 'scenario.max_accel_mps2={!r}'.format(float(a_max)),
               '--param', 'vehicle.max_accel_mps2={!r}'.format(float(vehicle)),
               '--summary-json', str(summary)]
        if domain_id is not None:
            cmd += ['--domain-id', str(domain_id)]
        env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep
                   + os.environ.get('PYTHONPATH', ''))
        done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=1800)
        if not summary.exists():
            return {'error': 'mission failed (status {}): {}'.format(
                done.returncode, (done.stderr or done.stdout).strip()[-300:])}
        data = json.loads(summary.read_text())
    data['vehicle_accel_mps2'] = vehicle
    return data


def main() -> int:
    """Print one plan line and one mission line per a_max."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--accel', type=float, nargs='+', default=[0.0, 1.0, 2.0, 5.0],
                        metavar='A', help='scenario.max_accel_mps2 values [m/s^2]')
    parser.add_argument('--runs', type=int, default=3, help='timed plans per value')
    parser.add_argument('--domain-id', type=int, default=None, help='DDS domain of missions')
    parser.add_argument('--no-mission', action='store_true', help='plans only')
    args = parser.parse_args()
    planner = Planner()
    for a_max in args.accel:
        p = plan_figures(a_max, args.runs, planner)
        print('a_max {:g} m/s^2: plan {:.6g} bit ({}{}), {:.3f} s median of {}, peak '
              'accel {:.4g} m/s^2'.format(a_max, p['planned_bits'], p['status'],
                                          '' if p['feasible'] else ', INFEASIBLE',
                                          p['plan_time_s'], args.runs, p['peak_accel_mps2']),
              flush=True)
        if args.no_mission:
            continue
        m = mission_figures(a_max, args.domain_id)
        if 'error' in m:
            print('  mission: ' + m['error'], flush=True)
            continue
        print('  mission (vehicle_sim a_max {:g} m/s^2): deviation max {:.4g} m, mean {:.3g} '
              'm; replans {}; planned {:.6g} bit, delivered {:.6g} bit ({:+.3g} %)'.format(
                  m['vehicle_accel_mps2'], m['max_deviation_m'], m['mean_deviation_m'],
                  m['replans'], m['planned_bits'], m['delivered_bits'], m['gap_percent']),
              flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
