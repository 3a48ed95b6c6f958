"""``uavbc bag ACTION BAG``: maintenance of recorded bags.

``uavbc bag repair BAG`` rebuilds the MCAP summary and ``metadata.yaml`` of a bag whose
recording was cut short (the recorder killed, the machine powered off), from the complete
records of its storage file, as ``ros2 bag reindex`` does
(:func:`uavbc_ros.analysis.bag_repair.repair_bag`).  It prints what was recovered and exits
0; a bag that cannot be repaired gives one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import sys

EXIT_OK = 0
EXIT_USAGE = 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Sub-actions of ``uavbc bag``."""
    actions = parser.add_subparsers(dest='bag_action', metavar='ACTION', required=True)
    repair = actions.add_parser(
        'repair', help='rebuild metadata.yaml and the MCAP summary of a bag cut short',
        description='Rebuild metadata.yaml and the MCAP summary (index, statistics, footer) '
        'of a bag from the complete records of its storage file, as ros2 bag reindex does.')
    repair.add_argument('bag', help='rosbag2 bag directory (MCAP storage)')


def run(args: argparse.Namespace) -> int:
    """Run the chosen action; returns the exit status."""
    from ..analysis.bag_repair import repair_bag, RepairError
    try:
        report = repair_bag(args.bag)
    except RepairError as err:
        print('uavbc bag repair: ' + ' '.join(str(err).split()), file=sys.stderr)
        return EXIT_USAGE
    span = ''
    if report.start_ns is not None:
        span = ', bag time {:.3f}-{:.3f} s'.format(report.start_ns * 1e-9, report.end_ns * 1e-9)
    print('repaired bag {}: {} messages on {} topics{}'.format(
        report.bag, report.message_count, len(report.topic_counts), span))
    lost = []
    if report.dropped_tail_bytes:
        lost.append('{} bytes of an unfinished record at the end dropped'.format(
            report.dropped_tail_bytes))
    if report.skipped_chunks:
        lost.append('{} undecodable chunk(s) skipped'.format(report.skipped_chunks))
    if report.orphan_messages:
        lost.append('{} message(s) of undefined channels skipped'.format(
            report.orphan_messages))
    if not lost and report.had_summary:
        lost.append('the file was complete')
    print('  ' + '; '.join(lost or ['nothing dropped']))
    print('  custom data from: {}'.format(report.custom_data_source))
    for topic, count in sorted(report.topic_counts.items()):
        print('  {:<40} {}'.format(topic, count))
    return EXIT_OK
