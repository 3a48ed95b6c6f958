"""The numerical core (``uavbc_ros.core``) imports without rclpy.

A fresh interpreter gets an import hook that refuses every ``rclpy`` module (and the ROS
message packages, whose Python code imports rclpy's type support), then imports every
module of the core found by walking the package.  Nothing may fail, and no refused module
may have been loaded.
"""

import importlib.machinery
import json
import subprocess
import sys
import textwrap

from package_info import REPO_ROOT
import pytest

CHILD = textwrap.dedent("""
    import importlib
    import importlib.abc
    import json
    import pkgutil
    import sys

    BLOCKED = ('rclpy', 'rosidl_runtime_py', 'rpyutils', 'std_msgs', 'nav_msgs',
               'geometry_msgs', 'sensor_msgs', 'diagnostic_msgs', 'std_srvs',
               'builtin_interfaces', 'rcl_interfaces', 'rosgraph_msgs')
    attempts = []


    class Refuse(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split('.')[0] in BLOCKED:
                attempts.append(name)
                raise ImportError('blocked for this test: ' + name)
            return None


    sys.meta_path.insert(0, Refuse())
    if sys.argv[1:] == ['probe']:   # only the hook: the core is walked by the main test
        try:
            import rclpy  # noqa: F401
        except ImportError:
            pass
        loaded = sorted(m for m in sys.modules if m.split('.')[0] in BLOCKED)
        print(json.dumps({'attempts': attempts, 'loaded': loaded}))
        sys.exit(0)
    import uavbc_ros.core as core
    imported, failed = [], {}
    for info in pkgutil.walk_packages(core.__path__, prefix='uavbc_ros.core.',
                                      onerror=lambda name: failed.setdefault(name, 'walk')):
        try:
            importlib.import_module(info.name)
            imported.append(info.name)
        except Exception as err:  # report every failure, not only the first
            failed[info.name] = '{}: {}'.format(type(err).__name__, err)
    loaded = sorted(m for m in sys.modules if m.split('.')[0] in BLOCKED)
    print(json.dumps({'imported': imported, 'failed': failed, 'attempts': attempts,
                      'loaded': loaded, 'core_file': core.__file__}))
""")


def _run_child(*args):
    proc = subprocess.run([sys.executable, '-c', CHILD, *args], cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_hook_blocks_rclpy():
    """The import hook really refuses rclpy, so the main test could fail."""
    report = _run_child('probe')
    assert 'rclpy' in report['attempts']
    assert 'rclpy' not in report['loaded']


@pytest.mark.slow
def test_every_core_module_imports_without_rclpy():
    """Every module under uavbc_ros/core imports and none touches rclpy or ROS messages."""
    report = _run_child()
    assert report['failed'] == {}, report['failed']
    assert report['attempts'] == [], 'core modules tried to import: {}'.format(
        report['attempts'])
    assert report['loaded'] == []
    core = REPO_ROOT / 'uavbc_ros' / 'core'
    # Python modules and subpackages, and the compiled solver when it is built (setup.py,
    # solvers/slot_ipm.py), at every depth
    names = set()
    for p in core.rglob('*'):
        if '__pycache__' in p.parts or not p.is_file():
            continue
        suffix = next((x for x in importlib.machinery.EXTENSION_SUFFIXES
                       if p.name.endswith(x)), None)   # the longest suffix comes first
        if p.suffix == '.py':
            parts = p.relative_to(core).with_suffix('').parts
            parts = parts[:-1] if parts[-1] == '__init__' else parts
        elif suffix:
            parts = p.relative_to(core).parent.parts + (p.name[:-len(suffix)],)
        else:
            continue
        if parts:
            names.add('.'.join(('uavbc_ros', 'core') + parts))
    assert sorted(report['imported']) == sorted(names)
    assert report['core_file'].startswith(str(REPO_ROOT))
