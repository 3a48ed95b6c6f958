"""Progress bar of long runs of plans (``uavbc reproduce``, ``uavbc sweep``): tqdm on stderr."""

from __future__ import annotations

import sys
from typing import TextIO


def progress_bar(total: int, label: str = '', stream: TextIO | None = None,
                 enabled: bool = True, unit: str = 'plan'):
    """Return a ``tqdm`` bar of ``total`` work items, written to ``stream`` (default stderr).

    On a terminal the bar is redrawn at most ten times a second; on a pipe or a file it is
    redrawn once per tenth of the work (and at the end), so logs stay short.  tqdm is
    imported here, when a run starts.
    """
    from tqdm import tqdm

    stream = stream if stream is not None else sys.stderr
    tty = bool(getattr(stream, 'isatty', lambda: False)())
    return tqdm(total=max(0, int(total)), desc=label, unit=unit, file=stream,
                disable=not enabled, dynamic_ncols=tty, leave=True,
                mininterval=0.1 if tty else 0.0,
                miniters=None if tty else max(1, int(total) // 10))
