"""Shared pytest set-up: DDS isolation for every test that starts ROS 2 processes.

Tests use localhost-only discovery and a ROS_DOMAIN_ID of their own, so that they never
talk to another ROS 2 system on the machine (or to a concurrent test run with another id).
Set UAVBC_TEST_DOMAIN_ID to choose the domain (default 77).  Child processes get
PYTHONFAULTHANDLER=1, so a crash in native code leaves Python tracebacks in their logs.
"""

import os
from pathlib import Path
import sys

os.environ['ROS_DOMAIN_ID'] = os.environ.get('UAVBC_TEST_DOMAIN_ID', '77')
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('MPLBACKEND', 'Agg')
# a node process that crashes in native code prints the Python stack of every thread to its
# log, which the tests include in their failure messages
os.environ.setdefault('PYTHONFAULTHANDLER', '1')

REPO_ROOT = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.executable).parent


def pytest_addoption(parser):
    """``--run-slow``: also run the tests marked ``slow`` (``make test`` and the CI do)."""
    parser.addoption('--run-slow', action='store_true', default=False,
                     help='also run the tests marked slow (seconds each: subprocesses, '
                          'full-strength plans, IPOPT, builds, lint); make test does')


def _runs_slow(config) -> bool:
    """Tell whether the whole slow tier is wanted: --run-slow, or a -m naming it."""
    return bool(config.getoption('--run-slow')
                or 'slow' in (config.getoption('markexpr') or ''))


def _named(config) -> tuple[str, ...]:
    """Node ids named on the command line, relative to the rootdir (``test/x.py::name``)."""
    named = []
    for arg in map(str, config.args):
        if '::' not in arg:
            continue
        path, rest = arg.split('::', 1)
        try:
            path = Path(path).resolve().relative_to(config.rootpath).as_posix()
        except ValueError:       # outside the rootdir: pytest names it as given
            pass
        named.append('{}::{}'.format(path, rest))
    return tuple(named)


def pytest_collection_modifyitems(config, items):
    """Deselect the ``slow`` tier unless it is wanted (:func:`_runs_slow`).

    ``pytest -m "not ros"`` is then the unit layer, well under a minute; ``make test``
    passes ``--run-slow`` and runs every test.  A test named by its node id always runs.
    """
    if _runs_slow(config):
        return
    named = _named(config)

    def is_named(nodeid: str) -> bool:     # the test itself, a parameter or a class of it
        return any(nodeid == n or nodeid.startswith((n + '[', n + '::')) for n in named)
    slow = [item for item in items if item.get_closest_marker('slow') is not None
            and not is_named(item.nodeid)]
    if slow:
        config.hook.pytest_deselected(items=slow)
        ids = {id(item) for item in slow}
        items[:] = [item for item in items if id(item) not in ids]


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    """Say how many slow tests were deselected, and how to run them."""
    if _runs_slow(config):
        return
    count = sum(1 for item in terminalreporter.stats.get('deselected', [])
                if item.get_closest_marker('slow') is not None)
    if count:
        terminalreporter.write_line('{} slow tests deselected: --run-slow runs them too '
                                    '(make test does)'.format(count))
