"""Every test that starts rclpy or DDS carries the ``ros`` marker.

``pytest -m "not ros"`` then runs only the tests without ROS (pytest.ini registers the
markers; docs/design.md, "Tests", lists them).  A module is marked as a whole with
``pytestmark = pytest.mark.ros``, a single test with ``@pytest.mark.ros``.  Two checks:

* in the source: a test module that imports rclpy, a ROS message package or a helper of
  test/ that imports them is marked as a whole, or each test function holding such an
  import is;
* at import: a fresh interpreter refuses rclpy and the ROS message packages, then imports
  every test module that is not marked as a whole; none may try to load them (through a
  ``uavbc_ros`` module, say).

Tests that start ROS processes through a command (``uavbc mission``, ``uavbc replay``, a
node executable, colcon) import nothing of ROS themselves: their modules are marked by hand.
"""

import ast
import json
import re
import subprocess
import sys
import textwrap

from package_info import REPO_ROOT
import pytest

TEST_DIR = REPO_ROOT / 'test'
#: Top-level modules of ROS 2 (rclpy, its Python dependencies, message and service packages).
ROS_MODULE = re.compile(r'^(rclpy|rpyutils|rosidl_runtime_py|rosbag2_py|launch_ros|'
                        r'.*_msgs|.*_srvs|.*_interfaces)$')


def _imports(tree: ast.AST) -> set:
    """Top-level names of every module imported anywhere in ``tree``."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split('.')[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split('.')[0])
    return names


def _ros_helpers() -> set:
    """Return the helpers of test/ (not test_*.py) that import ROS, directly or not."""
    trees = {p.stem: ast.parse(p.read_text(), filename=str(p))
             for p in TEST_DIR.glob('*.py') if not p.name.startswith(('test_', 'conftest'))}
    ros = {name for name, tree in trees.items()
           if any(ROS_MODULE.match(m) for m in _imports(tree))}
    grown = True
    while grown:
        more = {name for name, tree in trees.items() if _imports(tree) & ros} - ros
        ros |= more
        grown = bool(more)
    return ros


def _is_ros_mark(node: ast.AST) -> bool:
    """``pytest.mark.ros`` (also called, or inside a list / tuple)."""
    if isinstance(node, (ast.List, ast.Tuple)):
        return any(_is_ros_mark(e) for e in node.elts)
    if isinstance(node, ast.Call):
        node = node.func
    return (isinstance(node, ast.Attribute) and node.attr == 'ros'
            and isinstance(node.value, ast.Attribute) and node.value.attr == 'mark')


def _module_marked(tree: ast.Module) -> bool:
    return any(isinstance(node, ast.Assign) and _is_ros_mark(node.value)
               and any(isinstance(t, ast.Name) and t.id == 'pytestmark' for t in node.targets)
               for node in tree.body)


def _test_modules() -> dict:
    return {p.stem: ast.parse(p.read_text(), filename=str(p))
            for p in sorted(TEST_DIR.glob('test_*.py'))}


def test_markers_are_registered():
    """pytest.ini declares ros and slow (an unknown marker would only warn)."""
    text = (REPO_ROOT / 'pytest.ini').read_text()
    assert re.search(r'^\s+ros: ', text, re.M) and re.search(r'^\s+slow: ', text, re.M)


@pytest.mark.slow
def test_modules_importing_ros_are_marked():
    """An import of ROS sits in a module marked ros, or in a test function marked ros."""
    ros_names = _ros_helpers()
    assert {'exec_harness', 'process_harness'} <= ros_names, ros_names  # the check can fail

    def uses_ros(tree):
        return any(ROS_MODULE.match(m) or m in ros_names for m in _imports(tree))

    problems = []
    for name, tree in _test_modules().items():
        if _module_marked(tree):
            continue
        top_level = [n for n in tree.body if not isinstance(n, ast.FunctionDef)]
        if uses_ros(ast.Module(body=top_level, type_ignores=[])):
            problems.append('{}: imports ROS at module level, needs pytestmark'.format(name))
        for func in tree.body:
            if isinstance(func, ast.FunctionDef) and uses_ros(func) and not any(
                    _is_ros_mark(d) for d in func.decorator_list):
                problems.append('{}.{}: imports ROS, needs @pytest.mark.ros'.format(
                    name, func.name))
    assert not problems, problems


IMPORT_CHILD = textwrap.dedent("""
    import importlib
    import importlib.abc
    import json
    import re
    import sys

    ROS_MODULE = re.compile(sys.argv[1])
    current = [None]
    attempts = {}


    class Refuse(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if ROS_MODULE.match(name.split('.')[0]):
                attempts.setdefault(current[0], []).append(name)
                raise ImportError('refused by test_markers: ' + name)
            return None


    sys.meta_path.insert(0, Refuse())
    sys.path.insert(0, sys.argv[2])
    failed = {}
    for module in sys.argv[3:]:
        current[0] = module
        try:
            importlib.import_module(module)
        except Exception as err:
            failed[module] = '{}: {}'.format(type(err).__name__, err)
    print(json.dumps({'attempts': attempts, 'failed': failed}))
""")


@pytest.mark.slow
def test_unmarked_modules_load_no_ros_when_imported():
    """Test modules without the module-wide ros mark import no ROS, even indirectly."""
    unmarked = [name for name, tree in _test_modules().items() if not _module_marked(tree)]
    marked = [name for name, tree in _test_modules().items() if _module_marked(tree)]
    assert unmarked and marked
    # the probe: a marked module is refused, so the check can see an attempt
    probe = marked[0] if 'test_mission_start' not in marked else 'test_mission_start'
    proc = subprocess.run([sys.executable, '-c', IMPORT_CHILD, ROS_MODULE.pattern,
                           str(TEST_DIR), probe, *unmarked], cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert probe in report['attempts'], report
    offenders = {m: a for m, a in report['attempts'].items() if m != probe}
    assert not offenders, 'these modules load ROS: mark them ros: {}'.format(offenders)
    assert not {m: e for m, e in report['failed'].items() if m != probe}, report['failed']


@pytest.mark.parametrize('text', ['pytestmark = pytest.mark.ros',
                                  'pytestmark = [pytest.mark.ros, pytest.mark.slow]'])
def test_module_mark_is_recognised(text):
    """The source check understands both spellings of the module-wide mark."""
    assert _module_marked(ast.parse(text))
    assert not _module_marked(ast.parse('pytestmark = pytest.mark.slow'))
