#!/usr/bin/env python3
"""Write the generated part of uavbc_ros/core/solvers/plan_candidate.h from its Python definition.

The candidate kernel's parameter layout (the X-macro ``PLAN_CANDIDATE_PARAMETERS``) and
the codes of the harvest models it implements are defined once, in
``uavbc_ros/core/physics/kernel_layout.py`` and the ``kernel_code`` of each
``HarvestModel``; this script writes them between the BEGIN/END markers of the header.

Usage: ``python scripts/gen_kernel_layout.py [--check]``.  With ``--check`` nothing is
written and the exit status is 1 when the header is out of date.  Exit status 2 when the
header has no markers.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from uavbc_ros.core.physics import kernel_layout  # noqa: E402

HEADER = REPO / 'uavbc_ros' / 'core' / 'solvers' / 'plan_candidate.h'


def render(text: str) -> str:
    """Return ``text`` (the header) with its generated block replaced; ValueError if none."""
    start = text.find(kernel_layout.BEGIN)
    end = text.find(kernel_layout.END)
    if start < 0 or end < start:
        raise ValueError('{}: no {} ... {} block'.format(HEADER, kernel_layout.BEGIN,
                                                         kernel_layout.END))
    end = text.index('\n', end) + 1
    return text[:start] + kernel_layout.header_block() + text[end:]


def main(argv=None) -> int:
    """Regenerate or check the header."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--check', action='store_true',
                        help='only check that the header is up to date')
    args = parser.parse_args(argv)
    text = HEADER.read_text()
    try:
        new = render(text)
    except ValueError as err:
        print('gen_kernel_layout: {}'.format(err), file=sys.stderr)
        return 2
    if args.check:
        if new != text:
            print('gen_kernel_layout: {} is out of date; run scripts/gen_kernel_layout.py'
                  .format(HEADER.relative_to(REPO)), file=sys.stderr)
            return 1
        return 0
    if new != text:
        HEADER.write_text(new)
    return 0


if __name__ == '__main__':
    sys.exit(main())
