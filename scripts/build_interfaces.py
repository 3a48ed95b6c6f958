#!/usr/bin/env python3
"""Build the ``uavbc_interfaces`` message package into a Python environment.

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
* ``<prefix>/share/uavbc_interfaces`` (the ``.msg`` files, CMake config, ament index).

Usage: ``python scripts/build_interfaces.py --prefix .venv [--build-dir DIR]``.  Exit
status 0 when the message classes import afterwards, 1 (with the build log's tail) when a
step fails.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import shutil
import subprocess
import sys

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIR = REPO_ROOT / 'interfaces' / 'uavbc_interfaces'
CHECK = 'from uavbc_interfaces.msg import BackscatterCommand, Float64Stamped'


def _run(cmd: list[str], env: dict[str, str], log: Path) -> None:
    with log.open('a') as out:
        out.write('$ {}\n'.format(' '.join(cmd)))
        out.flush()
        proc = subprocess.run(cmd, env=env, stdout=out, stderr=subprocess.STDOUT)
    if proc.returncode != 0:
        tail = log.read_text(errors='replace').splitlines()[-40:]
        raise RuntimeError('{} failed (exit {}); last lines of {}:\n{}'.format(
            Path(cmd[0]).name, proc.returncode, log, '\n'.join(tail)))


def build(prefix: Path, build_dir: Path, jobs: int) -> None:
    """Configure, build and install ``uavbc_interfaces`` into ``prefix``."""
    cmake = shutil.which('cmake')
    if cmake is None:
        raise RuntimeError('cmake (>= 3.8) is required to build uavbc_interfaces: '
                           'install it (apt-get install cmake, or pip install cmake)')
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
    _run([cmake, '-S', str(PACKAGE_DIR), '-B', str(build_dir),
          '-DCMAKE_INSTALL_PREFIX={}'.format(prefix), '-DCMAKE_BUILD_TYPE=Release',
          '-DBUILD_TESTING=OFF', '-DPython3_EXECUTABLE={}'.format(python)], env, log)
    _run([cmake, '--build', str(build_dir), '--parallel', str(jobs)], env, log)
    _run([cmake, '--install', str(build_dir)], env, log)
    _run([str(python), '-c', CHECK], env, log)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--prefix', required=True, type=Path,
                        help='prefix of the Python environment (for example .venv)')
    parser.add_argument('--build-dir', type=Path, default=REPO_ROOT / 'build' / 'uavbc_interfaces',
                        help='CMake build directory (default build/uavbc_interfaces)')
    parser.add_argument('--jobs', type=int, default=os.cpu_count() or 1,
                        help='parallel build jobs (default: the number of CPUs)')
    args = parser.parse_args(argv)
    prefix = args.prefix.resolve()
    try:
        build(prefix, args.build_dir.resolve(), max(1, args.jobs))
    except RuntimeError as err:
        print('build_interfaces: {}'.format(err), file=sys.stderr)
        return 1
    print('build_interfaces: uavbc_interfaces installed into {}'.format(prefix))
    return 0


if __name__ == '__main__':
    sys.exit(main())
