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

"""ament_flake8 over the whole package (sources, setup.py and tests), 99 columns."""

from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(monkeypatch):
    """Lint every Python file of the package with the ament flake8 configuration."""
    # ament_flake8 checks the current directory; colcon test runs from the package root,
    # `make test` too, but a developer may start pytest from anywhere.  Folders starting
    # with '.' or '_' (.venv, __pycache__) are skipped by ament_flake8 itself; the colcon
    # output folders are skipped here in case someone built inside the source tree.
    monkeypatch.chdir(REPO_ROOT)
    rc, errors = main_with_errors(argv=['--exclude', 'build', 'install', 'log'])
    assert rc == 0, \
        'Found %d code style errors / warnings:\n' % len(errors) + \
        '\n'.join(errors)
