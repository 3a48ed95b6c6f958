"""Helpers shared by the uavbc subcommands: config options and error reporting."""

from __future__ import annotations

import argparse
import contextlib
import os
from pathlib import Path
import sys
from typing import Iterator, Mapping
import warnings

from uavbc_ros.core.config import Config, ConfigError, load_config


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--config FILE`` and repeatable ``--set KEY=VALUE``."""
    parser.add_argument('--config', metavar='FILE',
                        help='YAML file with any subset of the configuration keys '
                             '(defaults: config/default.yaml)')
    parser.add_argument('--set', dest='sets', action='append', default=[],
                        metavar='KEY=VALUE',
                        help='override one dotted key, e.g. --set scenario.duration_s=50 '
                             '(repeatable)')


def config_from_args(args: argparse.Namespace) -> Config:
    """Resolve the configuration; raises ConfigError with a one-line reason."""
    return load_config(getattr(args, 'config', None), getattr(args, 'sets', None))


def output_path_error(files: Mapping[str, object] | None = None,
                      dirs: Mapping[str, object] | None = None) -> str | None:
    """Check output paths before any work; return a one-line reason, or None when all are fine.

    ``files`` maps an option name (``'--summary-json'``) to the file path it names (None:
    not given): the path must not be a directory, its directory must exist and be writable,
    and an existing file must be writable.  ``dirs`` maps an option to a directory that is
    written into (created with its parents if missing): an existing path must be a writable
    directory, else its nearest existing ancestor must be a writable directory.  So a
    mission does not fly, and a plan is not solved, only to lose the result to a path that
    cannot be written.  A file system with less than :data:`MIN_FREE_BYTES` free (a full
    disk) is refused too (issue 20 D11).
    """
    for option, value in (files or {}).items():
        if value is None or value == '':
            continue
        path = Path(str(value))
        if path.is_dir():
            return '{} {}: is a directory, expected a file name'.format(option, path)
        parent = path.parent
        if not parent.exists():
            return '{} {}: directory {} does not exist'.format(option, path, parent)
        if not parent.is_dir():
            return '{} {}: {} is not a directory'.format(option, path, parent)
        if path.exists():
            if not os.access(path, os.W_OK):
                return '{} {}: the file is not writable'.format(option, path)
        elif not os.access(parent, os.W_OK | os.X_OK):
            return '{} {}: directory {} is not writable'.format(option, path, parent)
        full = _full_disk(option, path, parent)
        if full:
            return full
    for option, value in (dirs or {}).items():
        if value is None or value == '':
            continue
        path = Path(str(value))
        if path.exists():
            if not path.is_dir():
                return '{} {}: exists and is not a directory'.format(option, path)
            if not os.access(path, os.W_OK | os.X_OK):
                return '{} {}: directory is not writable'.format(option, path)
            full = _full_disk(option, path, path)
            if full:
                return full
            continue
        ancestor = path.parent
        while not ancestor.exists() and ancestor != ancestor.parent:
            ancestor = ancestor.parent
        if not ancestor.is_dir():
            return '{} {}: {} is not a directory'.format(option, path, ancestor)
        if not os.access(ancestor, os.W_OK | os.X_OK):
            return '{} {}: directory {} is not writable'.format(option, path, ancestor)
        full = _full_disk(option, path, ancestor)
        if full:
            return full
    return None


#: Free space below which an output's file system counts as full [bytes].
MIN_FREE_BYTES = 64 * 1024


def _full_disk(option: str, path: Path, directory: Path) -> str | None:
    try:
        stat = os.statvfs(directory)
    except OSError:
        return None   # no statvfs here: the write itself will tell
    free = stat.f_bavail * stat.f_frsize
    if free < MIN_FREE_BYTES:
        return ('{} {}: no space left on its file system ({} bytes free, at least {} '
                'needed)'.format(option, path, free, MIN_FREE_BYTES))
    return None


def emit(text: str) -> str | None:
    """Print ``text`` on stdout and flush; None, or a one-line reason when stdout fails.

    On a full disk or ``> /dev/full`` the write fails with ENOSPC; stdout is then pointed at
    /dev/null, so that the buffered rest cannot fail again (with a multi-line "Exception
    ignored" report) when Python exits (issue 20 D11).
    """
    try:
        print(text, flush=True)
    except OSError as err:
        with contextlib.suppress(OSError, ValueError):
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            os.close(devnull)
        return 'cannot write to stdout: {}'.format(err.strerror or err)
    return None


def write_output(path: Path, text: str) -> str | None:
    """Write ``text`` to ``path`` whole or not at all; None, or a one-line reason.

    The text goes to a temporary file in the same directory, which then replaces ``path``
    (a rename): a full disk (ENOSPC), a quota or an I/O error leave no truncated file and
    an existing ``path`` unchanged (issue 20 D11).
    """
    path = Path(path)
    tmp = path.with_name('.{}.{}.tmp'.format(path.name, os.getpid()))
    try:
        with open(tmp, 'w', encoding='utf-8') as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, path)
    except OSError as err:
        with contextlib.suppress(OSError):
            tmp.unlink()
        return 'cannot write {}: {}'.format(path, err.strerror or err)
    return None


class WarningLog(list):
    """One-line texts of the warnings raised in a :func:`collected_warnings` block."""


@contextlib.contextmanager
def collected_warnings() -> Iterator[WarningLog]:
    """Record Python warnings instead of letting them print multi-line text on stderr.

    numpy RuntimeWarnings and cvxpy's "Solution may be inaccurate" are caught.  Yields a
    list that, after the block, holds one line per distinct warning: its class, its first
    message line, where it was raised and how often, e.g.
    ``RuntimeWarning: overflow encountered in multiply (model.py:136, 2 times)``.  Nothing
    is silenced: the commands put the lines in their output and JSON (``warnings``).
    """
    log = WarningLog()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        try:
            yield log
        finally:
            counts: dict[str, int] = {}
            for item in caught:
                lines = str(item.message).strip().splitlines() or ['']
                text = '{}: {} ({}:{}'.format(item.category.__name__, lines[0][:200],
                                              Path(item.filename).name, item.lineno)
                counts[text] = counts.get(text, 0) + 1
            log.extend(text + (', {} times)'.format(n) if n > 1 else ')')
                       for text, n in counts.items())


def fail(message: str, code: int = 2) -> int:
    """Print ``uavbc: error: message`` on one line to stderr and return ``code``."""
    print('uavbc: error: ' + ' '.join(str(message).split()), file=sys.stderr)
    return code


__all__ = ['add_config_arguments', 'config_from_args', 'fail', 'ConfigError',
           'output_path_error', 'collected_warnings', 'emit', 'write_output']
