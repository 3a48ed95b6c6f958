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

"""ament_pep257 docstring lint over the whole package, tests included."""

from pathlib import Path

from ament_pep257.main import main
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
@pytest.mark.linter
@pytest.mark.pep257
def test_pep257(monkeypatch):
    """Check the docstrings of every Python file against the ament PEP 257 convention.

    The ament convention (ignore D100-D107, D203, D212, D404) plus D213: PEP 257 lets the
    summary start on the first line or the second, and this package starts it on the first.
    """
    monkeypatch.chdir(REPO_ROOT)
    rc = main(argv=['.', 'test', '--add-ignore', 'D213',
                    '--exclude', 'build', 'install', 'log'])
    # Note: ament_pep257 also applies D401 (imperative mood) to properties, which the
    # flake8-docstrings run of test_flake8 does not; check files with
    # `.venv/bin/ament_pep257 --add-ignore D213 -- FILE...` before committing.
    assert rc == 0, 'Found code style errors / warnings (see the captured stderr)'
