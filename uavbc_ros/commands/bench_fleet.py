"""Fleet benchmark (issue 21): BCD against IPOPT for K = 2, times, gains; prints markdown.

    uavbc bench --fleet [--plot FILE]
    PYTHONPATH=. python scripts/bench_fleet.py [--seeds 10] [--slots 40] [--png FILE]

Per seeded scenario (random source, destination and parallel start / end rows): the fleet
BCD with its benchmarks, IPOPT on the joint problem from the straight lines and from the
BCD plan; the ratio BCD / best feasible IPOPT.  Then the default mission (N = 200) for
K = 1..4: wall and CPU time of the plan, delivered bits, best single UB, independent.
Measurements print; nothing is asserted (the machine's load changes the times).
"""

import argparse
import time

import numpy as np

from uavbc_ros.core.config import Config
from uavbc_ros.core.fleet import FleetScenario, plan_fleet
from uavbc_ros.core.fleet.reference import solve_fleet_reference


def seeded(seed: int, slots: int) -> Config:
    """Return a random two-UB geometry with N = ``slots``."""
    rng = np.random.default_rng(seed)
    src = rng.uniform(-5, 10, 2)
    dst = src + rng.uniform(5, 15, 2) * np.array([1, rng.choice([-1, 1])])
    start = rng.uniform(-10, 0, 2)
    end = start + np.array([25.0, rng.uniform(-5, 5)])
    return Config.from_flat({
        'scenario.duration_s': slots * 0.5, 'cache.demand_bits': 1.0e5, 'fleet.size': 2,
        'scenario.source_xy_m': src.tolist(), 'scenario.destination_xy_m': dst.tolist(),
        'scenario.start_xy_m': start.tolist(), 'scenario.end_xy_m': end.tolist()})


def main(argv=None) -> None:
    """Run the benchmark and print the tables (options: see the module docstring)."""
    ap = argparse.ArgumentParser()
    ap.add_argument('--seeds', type=int, default=10)
    ap.add_argument('--slots', type=int, default=40)
    ap.add_argument('--sizes', default='1,2,3,4')
    ap.add_argument('--png', default='')
    measure(ap.parse_args(argv))


def measure(args) -> None:
    """Print the two tables for ``args`` (seeds, slots, sizes, png)."""
    print('| seed | BCD Mbit | IPOPT straight | IPOPT from BCD | BCD / best IPOPT |')
    print('|---|---|---|---|---|')
    for seed in range(args.seeds):
        cfg = seeded(seed, args.slots)
        fsc = FleetScenario.from_config(cfg)
        bcd = plan_fleet(cfg)
        values = []
        cells = []
        for start in ('straight', bcd):
            ev, info = solve_fleet_reference(fsc, start)[3:]
            cells.append('{:.5f}{}'.format(ev.objective_bits / 1e6,
                                           '' if ev.feasible else ' (infeasible)'))
            if ev.feasible:
                values.append(ev.objective_bits)
        best = max(values) if values else float('nan')
        print('| {} | {:.5f} | {} | {} | {:.3f} % |'.format(
            seed, bcd.objective_bits / 1e6, cells[0], cells[1],
            100.0 * bcd.objective_bits / best))
    print()
    print('| K | wall s | CPU s | fleet Mbit | best single Mbit | independent Mbit | '
          'gain vs single | gain vs independent | what dominates |')
    print('|---|---|---|---|---|---|---|---|---|')
    rows = []
    for k in [int(v) for v in args.sizes.split(',')]:
        cfg = Config.from_flat({'fleet.size': k})
        c0, w0 = time.process_time(), time.perf_counter()
        res = plan_fleet(cfg, benchmarks=False)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        bench = plan_fleet(cfg, benchmarks=True).benchmarks if k > 1 else {}
        single = bench.get('best_single', {}).get('objective_bits', res.objective_bits)
        indep = bench.get('independent', {})
        ind_v = indep.get('objective_bits', res.objective_bits)
        rows.append((k, res.objective_bits, single, ind_v))
        top = max(res.timings_s.items(), key=lambda kv: kv[1]) if res.timings_s else ('', 0)
        print('| {} | {:.2f} | {:.2f} | {:.4f} | {:.4f} | {:.4f}{} | {:+.2f} % | {:+.2f} % | '
              '{} {:.2f} s |'.format(
                  k, wall, cpu, res.objective_bits / 1e6, single / 1e6, ind_v / 1e6,
                  '' if indep.get('feasible', True) else ' (violates separation)',
                  100 * (res.objective_bits / single - 1),
                  100 * (res.objective_bits / ind_v - 1), top[0], top[1]))
    if args.png:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        ks = [r[0] for r in rows]
        fig, ax = plt.subplots(figsize=(6, 3.5))
        width = 0.27
        x = np.arange(len(ks))
        for i, (name, idx) in enumerate((('fleet (joint BCD)', 1), ('best single UB', 2),
                                         ('independent, tau <= 1/K', 3))):
            ax.bar(x + (i - 1) * width, [r[idx] / 1e6 for r in rows], width, label=name)
        ax.set_xticks(x, ['K = {}'.format(k) for k in ks])
        ax.set_ylabel('delivered [Mbit]')
        lo = min(min(r[1:]) for r in rows) / 1e6
        ax.set_ylim(lo * 0.98, None)
        ax.legend(fontsize=8)
        ax.set_title('Default mission, N = 200')
        fig.tight_layout()
        fig.savefig(args.png, dpi=120)
        print('\nplot written to', args.png)
