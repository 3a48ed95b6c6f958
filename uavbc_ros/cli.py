"""The ``uavbc`` command-line tool.

Each subcommand lives in its own module under :mod:`uavbc_ros.commands` and registers
itself in :data:`SUBCOMMANDS`.  User errors (bad config, bad files) exit with status 2 and a
one-line message, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# name -> (module, one-line help).  Only subcommands that exist are listed here.
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    'plan': ('uavbc_ros.commands.plan', 'plan a mission offline (BCD or a benchmark scheme)'),
    'sweep': ('uavbc_ros.commands.sweep', 'plan a grid of configuration values for several '
              'schemes: CSV, plot of served bits and gains, JSON (local processes or dask)'),
    'bench': ('uavbc_ros.commands.bench', 'planner speed: BCD against IPOPT, replanning, '
              'time and memory versus N, tau-step methods'),
    'reproduce': ('uavbc_ros.commands.reproduce', 'regenerate Figs 2-8 of the paper, the Lemma 1 '
                  'check and a report'),
    'replay': ('uavbc_ros.commands.replay', 'republish a recorded mission bag over DDS with its '
               'timing and QoS'),
    'report': ('uavbc_ros.commands.report', 'summary table, summary.json and plots of a recorded '
               'mission bag'),
    'mission': ('uavbc_ros.commands.mission', 'fly a simulated mission over DDS (planner, '
                'controller, channel, vehicle) faster than real time'),
    'bag': ('uavbc_ros.commands.bag', 'bag maintenance: repair rebuilds metadata.yaml and the '
            'MCAP summary of a bag cut short'),
}

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INFEASIBLE = 3


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """Parser with one sub-parser per registered subcommand.

    Subcommand modules import heavy libraries (solvers, plotting, rclpy), so only the module
    of ``only`` (the command being run) is imported; the others are listed with their help
    line.  ``only=None`` imports them all (used by tests and documentation).
    """
    parser = argparse.ArgumentParser(
        prog='uavbc',
        description='Plan, fly, record and analyse a cache-assisted UAV backscatter relay.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    for name, (module, help_text) in SUBCOMMANDS.items():
        sub_parser = sub.add_parser(name, help=help_text, description=help_text)
        if only is None or name == only:
            mod = importlib.import_module(module)
            mod.add_arguments(sub_parser)
            sub_parser.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``uavbc``; returns the exit status."""
    words = sys.argv[1:] if argv is None else list(argv)
    command = next((w for w in words if not w.startswith('-')), None)
    parser = build_parser(only=command if command in SUBCOMMANDS else '')
    args = parser.parse_args(words)
    if not getattr(args, 'command', None):
        parser.print_help()
        return EXIT_USAGE
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print('uavbc: interrupted', file=sys.stderr)
        return 130
    except BrokenPipeError:          # output piped into e.g. `head`: not an error
        sys.stderr.close()
        return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
