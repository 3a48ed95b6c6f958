#!/usr/bin/env python3
"""Measure the wall time of ``uavbc --help``, ``uavbc plan --help`` and ``uavbc plan``.

A measurement script, not a test: each command runs ``--runs`` times as a fresh process
(as a user starts it; stdout discarded); the script prints the median, the best and the
worst wall time of each, and the median CPU time (user + system, which depends less on
the other load of the machine).  The targets are < 0.5 s of wall time for the two help
texts and < 1 s for a plan of the default scenario.

    .venv/bin/python scripts/cli_startup.py --runs 10
"""

import argparse
from pathlib import Path
import resource
import statistics
import subprocess
import sys
import time

COMMANDS = (['--help'], ['plan', '--help'], ['sweep', '--help'], ['plan'])


def main() -> int:
    """Time each command; print one line per command."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=10, help='runs per command')
    parser.add_argument('--uavbc', default=str(Path(sys.executable).parent / 'uavbc'),
                        help='the uavbc executable (default: beside this Python)')
    args = parser.parse_args()
    for words in COMMANDS:
        times, cpu = [], []
        for _ in range(args.runs):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            start = time.perf_counter()
            proc = subprocess.run([args.uavbc, *words], stdout=subprocess.DEVNULL,
                                  stderr=subprocess.PIPE, text=True)
            times.append(time.perf_counter() - start)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
            if proc.returncode != 0:
                print('uavbc {}: exit {}: {}'.format(' '.join(words), proc.returncode,
                                                     proc.stderr.strip()), file=sys.stderr)
                return 1
        print('uavbc {:<12} wall median {:.3f} s, best {:.3f} s, worst {:.3f} s; CPU median '
              '{:.3f} s ({} runs)'.format(' '.join(words), statistics.median(times),
                                          min(times), max(times), statistics.median(cpu),
                                          args.runs))
    return 0


if __name__ == '__main__':
    sys.exit(main())
