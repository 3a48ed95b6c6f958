"""``uavbc report BAG --out DIR``: summary and plots of a recorded mission.

Reads the bag with ``rosbags`` only (no ROS runtime), prints a table, writes
``DIR/summary.json`` and four PNGs (``trajectory.png``, ``schedule.png``, ``energy.png``,
``delivered_bits.png``).  The model configuration used for the planned bits is, in order:
``--config``/``--set`` when given, else the configuration the recorder stored in the bag,
else the defaults; the summary says which (``config_source``).  Bad bags exit with status 2
and one line on stderr.

A bag of several UB namespaces (a fleet mission) without ``--namespace`` is reported UB by
UB and as a fleet (:mod:`.report_fleet`): ``fleet_trajectory.png`` and ``fleet_schedule.png``
draw every UB together, each UB's four plots go to ``DIR/ub<k>/``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys

from ..analysis.bag import BagError, read_info
from ..analysis.fleet import mission_namespaces
from ..analysis.mission import (config_from_bag, format_table, load_mission, planned_curves,
                                scenario_for, summarize)
from ..commands.common import collected_warnings, output_path_error
from ..core.config import ConfigError, load_config

EXIT_OK = 0
EXIT_USAGE = 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``uavbc report``."""
    parser.add_argument('bag', help='bag directory (or a single .mcap file)')
    parser.add_argument('--out', required=True, help='output directory for summary.json '
                        'and the PNG plots (created if missing)')
    parser.add_argument('--namespace', default=None,
                        help='UB namespace to report on when the bag holds several')
    parser.add_argument('--config', default=None,
                        help='config YAML for the model (default: the one stored in the bag, '
                        'else the defaults)')
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                        help='override a config key (repeatable)')
    parser.add_argument('--no-plots', action='store_true', help='write summary.json only')


def _error(text: str) -> int:
    print('uavbc report: {}'.format(text), file=sys.stderr)
    return EXIT_USAGE


def run(args: argparse.Namespace) -> int:
    """Run the report; returns the exit status."""
    bad_output = output_path_error(dirs={'--out': args.out})
    if bad_output:
        return _error(bad_output)
    if args.namespace is None:
        try:
            namespaces = mission_namespaces(read_info(args.bag))
        except BagError as err:
            return _error(str(err))
        if len(namespaces) > 1:     # a fleet: every UB, and the fleet plots (report_fleet)
            from .report_fleet import run_fleet
            return run_fleet(args, namespaces, _error)
    try:
        data = load_mission(args.bag, args.namespace)
    except BagError as err:
        return _error(str(err))
    try:
        if args.config is not None or args.set:
            cfg = load_config(args.config, args.set)
            source = 'command line ({})'.format(args.config or '--set on defaults')
        else:
            cfg = config_from_bag(data.info)
            source = 'bag custom_data'
            if cfg is None:
                cfg = load_config()
                source = 'defaults (config/default.yaml)'
    except (ConfigError, BagError) as err:
        return _error(str(err))
    out = Path(args.out)
    with collected_warnings() as numeric_warnings:
        summary = summarize(data, cfg, source)
        try:
            out.mkdir(parents=True, exist_ok=True)
            if not args.no_plots:
                sc, positions_source = scenario_for(data, cfg)
                from ..analysis.plots import write_plots
                paths = write_plots(data, sc, planned_curves(data, sc), positions_source, out)
                summary['plots'] = [p.name for p in paths]
        except OSError as err:
            return _error('cannot write to {}: {}'.format(out, err.strerror or err))
    summary['warnings'] = summary.get('warnings', []) + list(numeric_warnings)
    try:
        (out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    except OSError as err:
        return _error('cannot write to {}: {}'.format(out, err.strerror or err))
    print(format_table(summary))
    print('wrote {}'.format(out / 'summary.json'))
    return EXIT_OK
