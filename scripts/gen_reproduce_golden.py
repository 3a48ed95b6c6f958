#!/usr/bin/env python3
"""Record the plans of ``uavbc reproduce --figure all --quick`` as golden test data.

test/test_reproduce.py checks the trend claims of Sec. V on the output of the quick
reproduction.  Planning its points is most of the cost of that run, so the tests seed the
command's own resumable cache (``<out>/.cache``) with the point summaries stored here,
run the real command on them, and recompute a few points live against the stored ones
(every point in a test marked ``slow``).  Regenerate the file when the plans change on
purpose (a new model, a planner change), and say so in the commit::

    python scripts/gen_reproduce_golden.py            # rewrite the file (about 40 s CPU)
    python scripts/gen_reproduce_golden.py --check    # replan every point, compare, exit 1

The file holds, for each point, the complete flat configuration, the scheme and the
summary :func:`uavbc_ros.reproduction.runner.compute_point` returned.
"""

from __future__ import annotations

import argparse
import gzip
import json
from pathlib import Path
import sys
import tempfile
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from uavbc_ros import cli  # noqa: E402
from uavbc_ros.reproduction import fit, reproduce, runner  # noqa: E402

GOLDEN = REPO / 'test' / 'fixtures' / 'reproduce_quick_points.json.gz'
COMMAND = ['reproduce', '--figure', 'all', '--quick', '--no-progress']
#: relative tolerance of a replanned served_bits against the stored one.
REL_TOL = 1e-6


def record(jobs: int = 2) -> dict[str, Any]:
    """Run the quick reproduction in this process and return every planned point."""
    points: dict[runner.PointTask, dict[str, Any]] = {}
    real = runner.run_points

    def recording(tasks, *args, **kwargs):
        done = real(tasks, *args, **kwargs)
        points.update(done)
        return done

    reproduce.run_points = fit.run_points = recording
    try:
        with tempfile.TemporaryDirectory() as out:
            code = cli.main(COMMAND + ['--out', out, '--jobs', str(jobs)])
    finally:
        reproduce.run_points, fit.run_points = real, real
    if code != 0:
        raise SystemExit('uavbc {} exited {}'.format(' '.join(COMMAND), code))
    return {
        'source': 'scripts/gen_reproduce_golden.py: uavbc {}'.format(' '.join(COMMAND)),
        'code_version': runner.code_version(),
        'points': [{'flat': [[k, list(v) if isinstance(v, tuple) else v]
                             for k, v in task.flat],
                    'scheme': task.scheme, 'summary': summary}
                   for task, summary in sorted(points.items(),
                                               key=lambda kv: kv[0].key('golden'))],
    }


def load(path: Path = GOLDEN) -> dict[str, Any]:
    """Read the golden file."""
    with gzip.open(path, 'rt') as stream:
        return json.load(stream)


def task_of(point: dict[str, Any]) -> runner.PointTask:
    """Return the point's task under today's schema (keys it lacks take their defaults)."""
    from uavbc_ros.core.config import Config

    return runner.PointTask.make(Config.from_flat(dict(point['flat'])), point['scheme'])


def differences(point: dict[str, Any], summary: dict[str, Any],
                rel_tol: float = REL_TOL) -> list[str]:
    """How a replanned summary differs from the stored one (empty: they agree)."""
    stored = point['summary']
    out = []
    for key in ('status', 'feasible', 'failed_constraints'):
        if summary[key] != stored[key]:
            out.append('{}: {!r} now, {!r} stored'.format(key, summary[key], stored[key]))
    for key in ('served_bits', 'delivered_bits'):
        scale = max(abs(stored[key]), 1.0)
        if abs(summary[key] - stored[key]) > rel_tol * scale:
            out.append('{}: {!r} now, {!r} stored'.format(key, summary[key], stored[key]))
    return out


def check(jobs: int = 2) -> int:
    """Replan every stored point; print the ones that differ; 0 when none does."""
    data = load()
    tasks = {task_of(p): p for p in data['points']}
    done = runner.run_points(list(tasks), None, jobs, progress=False)
    bad = 0
    for task, point in tasks.items():
        diff = differences(point, done[task])
        if diff:
            bad += 1
            print('{} {}: {}'.format(point['scheme'], dict(point['flat'])['harvest.model'],
                                     '; '.join(diff)))
    print('{} of {} points differ from {}'.format(bad, len(tasks), GOLDEN.name))
    return 1 if bad else 0


def main(argv: list[str] | None = None) -> int:
    """Write (or, with --check, verify) the golden file."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--check', action='store_true',
                        help='replan every stored point and compare; exit 1 if one differs')
    parser.add_argument('--jobs', type=int, default=2)
    args = parser.parse_args(argv)
    if args.check:
        return check(args.jobs)
    data = record(args.jobs)
    GOLDEN.parent.mkdir(parents=True, exist_ok=True)
    with gzip.GzipFile(GOLDEN, 'wb', mtime=0) as stream:
        stream.write((json.dumps(data, indent=0, sort_keys=True) + '\n').encode())
    print('wrote {} points to {}'.format(len(data['points']), GOLDEN.relative_to(REPO)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
