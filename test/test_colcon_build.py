"""Build the package with colcon, as on a ROS 2 Jazzy machine, and inspect the install tree.

The package source is copied into ``<tmp>/src/uavbc_ros`` of a fresh workspace and built
with ``colcon build --merge-install --base-paths src src/uavbc_ros/interfaces`` (the
README's command: the message package ``uavbc_interfaces`` lives inside the repository,
where colcon does not look by default) from the virtual environment (colcon-ros from PyPI;
the environment's prefix stands in for a sourced ROS installation).  The test then checks
what ``ros2 run`` and ``ros2 launch`` rely on: the executables in ``install/lib/uavbc_ros``,
the ament index marker, the package manifest and the configuration in
``install/share/uavbc_ros``, and that the sourced workspace imports the installed copy of the
package and of the message package.
"""

import os
from pathlib import Path
import shutil
import subprocess
import sys

from package_info import node_entry_points, PACKAGE_NAME, REPO_ROOT
import pytest

pytestmark = pytest.mark.ros

VENV_BIN = Path(sys.executable).parent
# The node set of the topic contract; setup.py may register more.
REQUIRED_NODES = ('planner', 'backscatter_controller', 'channel_sim', 'vehicle_sim',
                  'setpoint_bridge', 'recorder')
# Never copied into the workspace: environments, colcon output, caches, run output.
EXCLUDED_TOP_LEVEL = {'.venv', '.git', 'build', 'install', 'log', 'out', '.pytest_cache',
                      '.hypothesis'}


def _ignore(directory, names):
    ignored = {n for n in names if n == '__pycache__' or n.endswith('.egg-info')}
    if Path(directory).resolve() == REPO_ROOT:
        ignored |= EXCLUDED_TOP_LEVEL & set(names)
    return ignored


def _build_env(tmp_path: Path) -> dict:
    env = dict(os.environ)
    env['PATH'] = str(VENV_BIN) + os.pathsep + env.get('PATH', '')
    env['COLCON_HOME'] = str(tmp_path / 'colcon_home')  # no user defaults.yaml
    env['PYTHONDONTWRITEBYTECODE'] = '1'
    for name in ('AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'PYTHONPATH'):
        env.pop(name, None)
    return env


def _ros_env(tmp_path: Path) -> dict:
    """Build environment as after ``source /opt/ros/jazzy/setup.bash``: the venv is ROS."""
    env = _build_env(tmp_path)
    prefix = str(VENV_BIN.parent)
    env['AMENT_PREFIX_PATH'] = prefix
    env['CMAKE_PREFIX_PATH'] = prefix
    return env


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """Return a workspace where ``colcon build --merge-install`` has succeeded."""
    tmp_path = tmp_path_factory.mktemp('colcon_ws')
    shutil.copytree(REPO_ROOT, tmp_path / 'src' / PACKAGE_NAME, ignore=_ignore)
    proc = subprocess.run(
        [str(VENV_BIN / 'colcon'), 'build', '--merge-install',
         '--base-paths', 'src', 'src/{}/interfaces'.format(PACKAGE_NAME),
         '--cmake-args', '-DBUILD_TESTING=OFF',
         '-DPython3_EXECUTABLE={}'.format(sys.executable),
         '--event-handlers', 'console_direct+'],
        cwd=tmp_path, env=_ros_env(tmp_path), capture_output=True, text=True,
        timeout=900)
    assert proc.returncode == 0, 'colcon build failed:\n{}\n{}'.format(
        proc.stdout[-8000:], proc.stderr[-8000:])
    return tmp_path


def test_copy_leaves_out_environment_and_output(workspace):
    """The copied source holds the package but none of the excluded folders."""
    src = workspace / 'src' / PACKAGE_NAME
    assert (src / 'package.xml').is_file()
    assert (src / 'setup.py').is_file()
    for name in EXCLUDED_TOP_LEVEL:
        assert not (src / name).exists(), name


def test_node_executables_installed(workspace):
    """Every NODE_ENTRY_POINTS name and ``uavbc`` is an executable in lib/uavbc_ros."""
    lib_dir = workspace / 'install' / 'lib' / PACKAGE_NAME
    assert set(REQUIRED_NODES) <= set(node_entry_points()), sorted(node_entry_points())
    names = ['uavbc'] + sorted(node_entry_points())
    missing = [n for n in names if not (lib_dir / n).is_file()]
    assert not missing, 'not installed in {}: {} (found {})'.format(
        lib_dir, missing, sorted(p.name for p in lib_dir.iterdir()))
    for name in names:
        assert os.access(lib_dir / name, os.X_OK), name
        assert (lib_dir / name).read_text().startswith('#!'), name


def test_ament_index_manifest_and_config_installed(workspace):
    """The ament index marker, package.xml and config/default.yaml are in share/."""
    share = workspace / 'install' / 'share'
    marker = share / 'ament_index' / 'resource_index' / 'packages' / PACKAGE_NAME
    assert marker.is_file(), marker
    assert (share / PACKAGE_NAME / 'package.xml').read_text() == \
        (REPO_ROOT / 'package.xml').read_text()
    assert (share / PACKAGE_NAME / 'config' / 'default.yaml').read_text() == \
        (REPO_ROOT / 'config' / 'default.yaml').read_text()
    for path in sorted(p for pattern in ('*.yaml', '*.rviz', '*.json')
                       for p in (REPO_ROOT / 'config').glob(pattern)):
        assert (share / PACKAGE_NAME / 'config' / path.name).is_file(), path.name


def test_sourced_workspace_uses_installed_package(workspace):
    """After ``source install/setup.bash`` the index and imports point into install/.

    The installed copy also has the compiled step solver (with the line search's candidate
    evaluation) next to its Python modules.
    """
    install = workspace / 'install'
    script = (
        'source "{}/setup.bash" && "{}" -c "'
        'import uavbc_ros, uavbc_ros.core.config; '
        'from uavbc_ros.core.solvers import slot_ipm; '
        'from ament_index_python.packages import get_package_share_directory as share; '
        'print(slot_ipm.available() and slot_ipm.PLAN_CANDIDATE is not None); '
        'from uavbc_interfaces.msg import Float64Stamped; '
        'import uavbc_interfaces; print(uavbc_interfaces.__file__); '
        'print(uavbc_ros.__file__); print(share(\'uavbc_ros\'))"').format(
            install, sys.executable)
    env = _build_env(workspace)
    proc = subprocess.run(['bash', '-c', script], cwd=workspace, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    compiled, interfaces_file, module_file, share_dir = proc.stdout.split()[-4:]
    assert compiled == 'True'       # colcon compiled both C files (setup.py ext_modules)
    # the message package colcon built, not the copy that make venv put into the venv
    assert Path(interfaces_file).resolve().is_relative_to(install.resolve()), interfaces_file
    assert Path(module_file).resolve().is_relative_to(install.resolve()), module_file
    assert Path(share_dir).resolve() == (install / 'share' / PACKAGE_NAME).resolve()


def test_installed_uavbc_runs(workspace):
    """The installed ``uavbc`` entry point starts and prints its help."""
    install = workspace / 'install'
    env = _build_env(workspace)
    site = sorted((install / 'lib').glob('python3*/site-packages'))
    assert site, 'no site-packages in the install tree'
    env['PYTHONPATH'] = str(site[0])
    proc = subprocess.run([str(install / 'lib' / PACKAGE_NAME / 'uavbc'), '--help'],
                          cwd=workspace, env=env, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'usage: uavbc' in proc.stdout
