"""``uavbc reproduce``: regenerate Figs 2-8 of the paper, the Lemma 1 check and a report.

Writes ``figN.csv``/``figN.png`` (and ``figN_delivered.csv``, ``figN_status.csv``),
``lemma1.csv``, ``sensitivity.csv``, ``fit.csv`` (``--figure fit``), ``printed_numbers.csv``,
``claims.csv``, ``config_used.json`` and ``report.md`` into ``--out`` (the last four describe
the targets of this run only).
Finished plans are cached under ``OUT/.cache`` so an interrupted run resumes and a repeated
one takes seconds.  See ``docs/reproduction.md``.
"""

from __future__ import annotations

import argparse
import sys

from ..cli import EXIT_OK, EXIT_USAGE
from ..core.config import ConfigError, load_config, parse_set_options, read_config_file
from ..reproduction.figures import ASSUMPTION_SETS
from ..reproduction.reproduce import (ALL_TARGETS, NAMED_TARGETS, overridden_settings,
                                      parse_selection, run_reproduction)
from ..reproduction.runner import default_jobs


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``uavbc reproduce``."""
    parser.add_argument('--figure', default='all',
                        help='what to reproduce: {} or all (all but {}); a comma list is '
                        'allowed (default: all)'.format(', '.join(ALL_TARGETS + NAMED_TARGETS),
                                                        ', '.join(NAMED_TARGETS)))
    parser.add_argument('--assumptions', default='fitted', choices=ASSUMPTION_SETS,
                        help='unstated inputs of the figures: fitted (per figure group, the '
                        'alpha fitted to the printed numbers by --figure fit) or alpha2 (the '
                        'project default alpha = 2); --set/--config keys win over both '
                        '(default: fitted)')
    parser.add_argument('--quick', action='store_true',
                        help='fewer sweep points and Monte Carlo samples (what the tests use)')
    parser.add_argument('--out', required=True, metavar='DIR', help='output directory')
    parser.add_argument('--jobs', type=int, default=None,
                        help='worker processes (default: the available cores)')
    parser.add_argument('--config', metavar='FILE', default=None,
                        help="YAML file with base settings (e.g. alpha); the figures' own "
                        'values override it (with a warning naming each key)')
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                        help="override a base configuration key (repeatable); a figure's own "
                        'value wins, with a warning naming the key')
    parser.add_argument('--no-cache', action='store_true',
                        help='recompute every plan (the cache is neither read nor written)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    parser.add_argument('--no-plots', action='store_true',
                        help='write the CSV files, claims and report but no PNG files')
    parser.add_argument('--seed', type=int, default=0, help='seed of the Lemma 1 Monte Carlo')


def run(args: argparse.Namespace) -> int:
    """Run the reproduction; EXIT_USAGE with a one-line message on bad input."""
    try:
        selection = parse_selection(args.figure)
        base = load_config(args.config, args.set)
        user_keys = dict.fromkeys(read_config_file(args.config) if args.config else {},
                                  '--config {}'.format(args.config))
        user_keys.update(dict.fromkeys(parse_set_options(args.set), '--set'))
    except (ValueError, ConfigError) as err:
        print('uavbc reproduce: {}'.format(err), file=sys.stderr)
        return EXIT_USAGE
    jobs = args.jobs if args.jobs is not None else default_jobs()
    if jobs < 1:
        print('uavbc reproduce: --jobs must be >= 1, got {}'.format(jobs), file=sys.stderr)
        return EXIT_USAGE
    for warning in overridden_settings(selection, base, user_keys):
        print('uavbc reproduce: ' + warning, file=sys.stderr)
    try:
        rep = run_reproduction(selection, args.out, base, quick=args.quick, jobs=jobs,
                               progress=not args.no_progress, use_cache=not args.no_cache,
                               seed=args.seed, assumptions=args.assumptions,
                               user_keys=user_keys, plots=not args.no_plots)
    except OSError as err:
        print('uavbc reproduce: cannot write to {}: {}'.format(args.out, err),
              file=sys.stderr)
        return EXIT_USAGE
    held = sum(c.holds for c in rep.claims)
    print('wrote {} files to {} ({} plans computed, {} cached); {} of {} trend claims '
          'hold'.format(len(rep.paths), rep.out_dir, rep.computed, rep.cached, held,
                        len(rep.claims)))
    for group, fits in rep.fits.items():
        best = fits[0]
        print('  fit {}: {}, alpha = {:.4f}; mean |ln(ours/paper)| = {:.4f}; {} of {} printed '
              'numbers within 15 %'.format(group, ', '.join(
                  '{}={}'.format(k, v) for k, v in best.choices.items()), best.alpha,
                  best.score, best.within, len(best.points)))
    for claim in rep.claims:
        if not claim.holds:
            print('  does not hold: {} {}: {}'.format(claim.figure, claim.claim, claim.detail))
    return EXIT_OK
