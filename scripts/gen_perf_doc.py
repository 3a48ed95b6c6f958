#!/usr/bin/env python3
"""Write the measured tables of docs/performance.md from a ``uavbc bench`` JSON.

The tables are the Markdown rendering of ``uavbc bench`` itself
(:func:`uavbc_ros.commands.bench.format_markdown`) of ``docs/data/bench.json``, placed
between the two marker lines of the page; nothing else of the page is touched.

Usage::

    uavbc bench --out docs/data/bench.json --plot docs/img/bench_time_vs_n.png
    python scripts/gen_perf_doc.py            # rewrite the tables of docs/performance.md
    python scripts/gen_perf_doc.py --check    # exit 1 if they differ from the JSON
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from uavbc_ros.commands.bench import format_markdown  # noqa: E402

DOC = REPO / 'docs' / 'performance.md'
BENCH_JSON = REPO / 'docs' / 'data' / 'bench.json'
BEGIN = '<!-- BEGIN GENERATED BENCH TABLES (scripts/gen_perf_doc.py) -->'
END = '<!-- END GENERATED BENCH TABLES -->'


def render(doc_text: str, report: dict) -> str:
    """``doc_text`` with the text between the markers replaced by the tables of ``report``."""
    head, sep, rest = doc_text.partition(BEGIN)
    body, sep2, tail = rest.partition(END)
    if not sep or not sep2:
        raise ValueError('{} must hold the lines {!r} and {!r}'.format(DOC.name, BEGIN, END))
    return head + BEGIN + '\n' + format_markdown(report) + END + tail


def main() -> int:
    """Rewrite (or with --check compare) the generated tables; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--check', action='store_true',
                        help='exit 1 if the page is out of date, change nothing')
    parser.add_argument('--json', type=Path, default=BENCH_JSON, metavar='FILE',
                        help='the bench JSON (default: docs/data/bench.json)')
    parser.add_argument('--doc', type=Path, default=DOC, metavar='FILE',
                        help='the page to update (default: docs/performance.md)')
    args = parser.parse_args()
    try:
        report = json.loads(args.json.read_text())
        text = args.doc.read_text()
        new = render(text, report)
    except (OSError, ValueError, KeyError, TypeError) as err:
        print('gen_perf_doc: {}: {}'.format(type(err).__name__, err), file=sys.stderr)
        return 2
    if args.check:
        if new != text:
            print('gen_perf_doc: {} is out of date with {}: run scripts/gen_perf_doc.py'
                  .format(args.doc, args.json), file=sys.stderr)
            return 1
        return 0
    if new != text:
        args.doc.write_text(new)
        print('gen_perf_doc: wrote {}'.format(args.doc))
    return 0


if __name__ == '__main__':
    sys.exit(main())
