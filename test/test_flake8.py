# Copyright 2026 uavbc_ros maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""ament_flake8 over the whole package (sources, setup.py and tests), 99 columns.

It runs as its own process: flake8 forks a pool of workers, and a fork of the pytest
process (threads of earlier in-process node tests, rclpy's among them) may deadlock in the
child on a lock some other thread held at the fork (seen once: the test ran past its
timeout inside flake8's pool).
"""

from pathlib import Path
import subprocess
import sys

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
# the module's entry point in this interpreter (a venv, or a ROS install under colcon test)
AMENT_FLAKE8 = [sys.executable, '-c', 'import sys; from ament_flake8.main import main; '
                'sys.exit(main())']


@pytest.mark.slow
@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    """Lint every Python file of the package with the ament flake8 configuration."""
    # ament_flake8 checks the current directory; colcon test runs from the package root,
    # `make test` too, but a developer may start pytest from anywhere.  Folders starting
    # with '.' or '_' (.venv, __pycache__) are skipped by ament_flake8 itself; the colcon
    # output folders are skipped here in case someone built inside the source tree.
    proc = subprocess.run(AMENT_FLAKE8 + ['--exclude', 'build', 'install', 'log'],
                          cwd=REPO_ROOT, capture_output=True, text=True, timeout=540)
    assert proc.returncode == 0, 'ament_flake8 found code style errors:\n' + \
        proc.stdout[-20000:] + proc.stderr[-4000:]
