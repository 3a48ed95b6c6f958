#!/usr/bin/env python3
"""Build the message packages of ``interfaces/`` into a Python environment.

The packages, in build order: ``uavbc_interfaces`` (this project's messages) and
``px4_msgs`` (the three PX4 messages of ``px4_bridge``, definitions from PX4/px4_msgs
release/1.15; see ``interfaces/px4_msgs/README.md``).

``make demo`` and ``make test`` run this after installing the requirements, so that the
virtual environment can import ``uavbc_interfaces.msg`` like any other ROS 2 message
package.  The package is a regular ``ament_cmake`` / ``rosidl`` interface package
(``interfaces/uavbc_interfaces``); on a ROS 2 installation colcon builds it instead
(README, "Use on a ROS 2 Jazzy install").  Here the generators come from the ROS 2 Jazzy
wheels on PyPI, and the package is configured, built and installed with plain CMake into
the environment's prefix:

* ``<prefix>/lib/python3.X/site-packages/uavbc_interfaces`` (the Python message classes),
* ``<prefix>/lib/libuavbc_interfaces__*.so`` (type support; the ROS wheels put
  ``<prefix>/lib`` on the library path of every Python process of the environment),
* ``<prefix>/share/uavbc_interfaces`` (the ``.msg`` and ``.action`` files, CMake config,
  ament index).

Usage: ``python scripts/build_interfaces.py --prefix .venv [--build-dir DIR]
[--package NAME ...]``.  Each package gets its own CMake build directory under
``--build-dir``.  Exit status 0 when the message classes import afterwards, 1 (with the
build log's tail) when a step fails.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import shutil
import subprocess
import sys
import time

REPO_ROOT = Path(__file__).resolve().parents[1]
INTERFACES_DIR = REPO_ROOT / 'interfaces'
#: Package name -> import check run after its install (in build order).
PACKAGES = {
    'uavbc_interfaces': 'from uavbc_interfaces.msg import BackscatterCommand, Float64Stamped, '
                        'Schedule; from uavbc_interfaces.action import Replan',
    'px4_msgs': 'from px4_msgs.msg import OffboardControlMode, TrajectorySetpoint, '
                'VehicleLocalPosition',
}
#: Kept for callers of the single-package version of this script.
PACKAGE_DIR = INTERFACES_DIR / 'uavbc_interfaces'
CHECK = PACKAGES['uavbc_interfaces']


def _run(cmd: list[str], env: dict[str, str], log: Path) -> None:
    with log.open('a') as out:
        out.write('$ {}\n'.format(' '.join(cmd)))
        out.flush()
        proc = subprocess.run(cmd, env=env, stdout=out, stderr=subprocess.STDOUT)
    if proc.returncode != 0:
        tail = log.read_text(errors='replace').splitlines()[-40:]
        raise RuntimeError('{} failed (exit {}); last lines of {}:\n{}'.format(
            Path(cmd[0]).name, proc.returncode, log, '\n'.join(tail)))


def build(prefix: Path, build_dir: Path, jobs: int, package: str = 'uavbc_interfaces'
          ) -> None:
    """Configure, build and install the message package ``package`` into ``prefix``."""
    package_dir = INTERFACES_DIR / package
    check = PACKAGES[package]
    cmake = shutil.which('cmake')
    if cmake is None:
        raise RuntimeError('cmake (>= 3.8) is required to build {}: '
                           'install it (apt-get install cmake, or pip install cmake)'.format(
                               package))
    python = prefix / 'bin' / 'python'
    if not python.exists():
        raise RuntimeError('no Python environment at {} (bin/python missing)'.format(prefix))
    env = dict(os.environ)
    env['AMENT_PREFIX_PATH'] = str(prefix)
    env['CMAKE_PREFIX_PATH'] = str(prefix)
    env['PATH'] = str(prefix / 'bin') + os.pathsep + env.get('PATH', '')
    env.pop('PYTHONPATH', None)
    build_dir.mkdir(parents=True, exist_ok=True)
    log = build_dir / 'build.log'
    log.write_text('')
    _run([cmake, '-S', str(package_dir), '-B', str(build_dir),
          '-DCMAKE_INSTALL_PREFIX={}'.format(prefix), '-DCMAKE_BUILD_TYPE=Release',
          '-DBUILD_TESTING=OFF', '-DPython3_EXECUTABLE={}'.format(python)], env, log)
    _run([cmake, '--build', str(build_dir), '--parallel', str(jobs)], env, log)
    _run([cmake, '--install', str(build_dir)], env, log)
    _run([str(python), '-c', check], env, log)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--prefix', required=True, type=Path,
                        help='prefix of the Python environment (for example .venv)')
    parser.add_argument('--build-dir', type=Path, default=REPO_ROOT / 'build',
                        help='parent of the CMake build directories, one per package '
                             '(default build/)')
    parser.add_argument('--package', dest='packages', action='append', choices=list(PACKAGES),
                        help='build only this package (repeatable; default: all, in order)')
    parser.add_argument('--jobs', type=int, default=os.cpu_count() or 1,
                        help='parallel build jobs (default: the number of CPUs)')
    args = parser.parse_args(argv)
    prefix = args.prefix.resolve()
    for package in args.packages or list(PACKAGES):
        started = time.monotonic()
        try:
            build(prefix, args.build_dir.resolve() / package, max(1, args.jobs), package)
        except RuntimeError as err:
            print('build_interfaces: {}'.format(err), file=sys.stderr)
            return 1
        print('build_interfaces: {} installed into {} ({:.1f} s)'.format(
            package, prefix, time.monotonic() - started))
    return 0


if __name__ == '__main__':
    sys.exit(main())
