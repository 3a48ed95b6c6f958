#!/usr/bin/env python3
"""Record the best IPOPT plan of each scenario of test/test_bcd_vs_ipopt.py as golden data.

test/test_bcd_vs_ipopt.py holds the BCD planner to 99.9 % of the best IPOPT local optimum
(three starts: straight line, via the midpoint, the BCD plan) on 33 scenarios.  Solving
IPOPT is most of its cost, so the fast test compares the live BCD plan with the stored best
IPOPT plan, which it first re-evaluates under today's model and true constraints (so a
stored number is never taken on trust); a few scenarios are solved by IPOPT live, and the
test marked ``slow`` solves them all.  Regenerate when the model or the scenarios change::

    python scripts/gen_ipopt_golden.py           # rewrite the file
    python scripts/gen_ipopt_golden.py --check   # solve again, exit 1 if a value moved
"""

from __future__ import annotations

import argparse
import gzip
import json
from pathlib import Path
import sys
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / 'test'))

from test_bcd_vs_ipopt import CASES  # noqa: E402  (test/test_bcd_vs_ipopt.py)
from uavbc_ros.core.config import Config  # noqa: E402
from uavbc_ros.core.planner import plan_mission, Planner  # noqa: E402
from uavbc_ros.core.reference_ipopt import best_reference  # noqa: E402

GOLDEN = REPO / 'test' / 'fixtures' / 'bcd_vs_ipopt_reference.json.gz'
#: relative tolerance of --check on the best IPOPT objective.
REL_TOL = 1e-6


def solve(name: str, planner: Planner) -> dict[str, Any]:
    """Best feasible IPOPT result of one scenario, from the test's three starts."""
    cfg = Config.from_flat(CASES[name])
    bcd = plan_mission(cfg, planner=planner)
    best, results = best_reference(cfg, starts=('straight', 'via_midpoint', bcd),
                                   check_demand=False)
    return {'overrides': CASES[name], 'feasible': bool(best.feasible), 'start': best.start,
            'objective_bits': float(best.objective_bits),
            'starts': {r.start: float(r.objective_bits) for r in results},
            'q_xy_m': best.q_xy_m.tolist(), 'tau': best.tau.tolist(),
            'eta': best.eta.tolist()}


def load(path: Path = GOLDEN) -> dict[str, Any]:
    """Read the golden file."""
    with gzip.open(path, 'rt') as stream:
        return json.load(stream)


def main(argv: list[str] | None = None) -> int:
    """Write (or, with --check, verify) the golden file."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--check', action='store_true',
                        help='solve every scenario again; exit 1 if a best value moved')
    args = parser.parse_args(argv)
    planner = Planner()
    cases = {name: solve(name, planner) for name in CASES}
    if args.check:
        stored = load()['cases']
        moved = [name for name in CASES if name not in stored or abs(
            cases[name]['objective_bits'] - stored[name]['objective_bits'])
            > REL_TOL * stored[name]['objective_bits']]
        print('{} of {} scenarios moved: {}'.format(len(moved), len(CASES), moved))
        return 1 if moved else 0
    data = {'source': 'scripts/gen_ipopt_golden.py (best_reference, starts straight, '
                      'via_midpoint and the BCD plan, check_demand=False)',
            'cases': cases}
    with gzip.GzipFile(GOLDEN, 'wb', mtime=0) as stream:
        stream.write((json.dumps(data, indent=0, sort_keys=True) + '\n').encode())
    print('wrote {} scenarios to {}'.format(len(cases), GOLDEN.relative_to(REPO)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
