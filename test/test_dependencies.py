"""Declared dependencies: setup.py (pip), requirements files (make), package.xml (rosdep).

The runtime is what the package imports outside the bench and the reference solver; ROS 2
is the extra ``[ros]`` (an apt ROS install has no pip distribution of rclpy, so it cannot be
an ``install_requires``); the test, lint and reference tools are extras and
requirements-test.txt, never the runtime.
"""

import ast
import re
import sys
import xml.etree.ElementTree as ElementTree

from package_info import PACKAGE_NAME, recorded_setup_kwargs, REPO_ROOT
import pytest

#: import name -> distribution name, where they differ.
DISTRIBUTION = {'yaml': 'pyyaml',
                # cvxpy without the default solvers it bundles (SCS, HiGHS)
                'cvxpy': 'cvxpy-base',
                # backports.zstd: rosbags' own dependency for zstd-compressed bags (< 3.14)
                'backports': 'rosbags'}
#: Standard-library modules of newer Pythons, imported with a fallback (zstd in 3.14).
NEWER_STDLIB = {'compression'}
#: The project's own message packages (interfaces/), built by scripts/build_interfaces.py.
OWN_ROS_PACKAGES = {'uavbc_interfaces', 'px4_msgs'}
#: package.xml key of each runtime distribution.
ROSDEP_KEY = {'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'pyyaml': 'python3-yaml',
              'matplotlib': 'python3-matplotlib', 'cvxpy-base': 'python3-cvxpy-pip',
              'osqp': 'python3-osqp-pip', 'clarabel': 'python3-clarabel-pip',
              'ecos': 'python3-ecos-pip', 'rosbags': 'python3-rosbags-pip',
              'tqdm': 'python3-tqdm'}
#: Modules only the bench, the IPOPT cross-check and ``uavbc sweep --dask`` import.
OPTIONAL = {'casadi': 'reference', 'psutil': 'reference', 'dask': 'dask'}
ROS_MODULE = re.compile(r'^(rclpy|.*_msgs|.*_srvs|.*_interfaces)$')


def _name(requirement: str) -> str:
    return re.split(r'[\[=<>~! ;]', requirement.strip())[0].lower().replace('_', '-')


def _requirements(filename: str) -> list:
    return [_name(line) for line in (REPO_ROOT / filename).read_text().splitlines()
            if line.strip() and not line.strip().startswith('#')]


@pytest.fixture(scope='module')
def setup_kwargs():
    """install_requires, extras_require and tests_require of setup.py (package_info)."""
    return recorded_setup_kwargs()


def _third_party_imports() -> dict:
    """Top-level third-party module -> files of the package that import it."""
    found = {}
    for path in sorted((REPO_ROOT / PACKAGE_NAME).rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.')[0]
                if top not in sys.stdlib_module_names and top != PACKAGE_NAME:
                    found.setdefault(top, set()).add(path.name)
    return found


def test_runtime_imports_are_install_requires_or_extras(setup_kwargs):
    """Each imported library is a runtime requirement, a ROS wheel of [ros], or optional."""
    runtime = {_name(r) for r in setup_kwargs['install_requires']}
    extras = {k: {_name(r) for r in v} for k, v in setup_kwargs['extras_require'].items()}
    problems = []
    for module, users in sorted(_third_party_imports().items()):
        if module in NEWER_STDLIB:
            continue
        if module in OWN_ROS_PACKAGES:
            assert (REPO_ROOT / 'interfaces' / module / 'package.xml').is_file(), module
            continue
        dist = DISTRIBUTION.get(module, module).replace('_', '-')
        if ROS_MODULE.match(module):
            ok = 'ros-jazzy-' + dist in extras['ros']
        elif module in OPTIONAL:
            ok = dist in extras[OPTIONAL[module]] and dist not in runtime
        else:
            ok = dist in runtime
        if not ok:
            problems.append('{} (imported by {})'.format(module, sorted(users)))
    assert not problems, problems
    assert {'cvxpy-base', 'osqp'} <= runtime


def test_ros_and_tools_are_not_runtime_requirements(setup_kwargs):
    """No ROS wheel, test runner, linter, colcon or casadi in install_requires."""
    runtime = {_name(r) for r in setup_kwargs['install_requires']}
    assert not [r for r in runtime if r.startswith('ros-')]
    assert not runtime & {'pytest', 'hypothesis', 'casadi', 'flake8', 'colcon-common-extensions',
                          'setuptools', 'mcap', 'dask', 'psutil'}
    extras = setup_kwargs['extras_require']
    assert set(extras) >= {'ros', 'reference', 'test', 'dev', 'dask'}
    assert 'casadi' in {_name(r) for r in extras['reference']}
    # [test] is everything the test suite imports; [dev] adds the build tools
    assert set(extras['reference']) | set(extras['ros']) | set(extras['dask']) <= \
        set(extras['test'])
    assert set(extras['test']) <= set(extras['dev'])
    assert setup_kwargs['tests_require'] == extras['test']


def test_requirement_files_match_setup_and_are_pinned(setup_kwargs):
    """requirements.txt = runtime + [ros] (+ build tools); requirements-test.txt = the rest.

    requirements.txt may add build tools of the environment (setuptools, wheel, ROS wheels
    used to build it), never another library.  Every name in either file has a pin in
    constraints.txt.
    """
    runtime = _requirements('requirements.txt')
    tests = _requirements('requirements-test.txt')
    declared = {_name(r) for r in setup_kwargs['install_requires']} | \
        {_name(r) for r in setup_kwargs['extras_require']['ros']}
    assert declared <= set(runtime)
    # build tools of the environment: the editable install, and catkin_pkg, which
    # ament_cmake runs to read package.xml when make venv builds interfaces/
    extra = set(runtime) - declared - {'setuptools', 'wheel', 'catkin-pkg'}
    assert not [n for n in extra if not n.startswith('ros-jazzy-')], extra
    assert set(tests) == {_name(r) for r in setup_kwargs['extras_require']['test']} - declared
    assert not set(runtime) & set(tests)
    pins = {_name(line.split('==')[0]) for line in
            (REPO_ROOT / 'constraints.txt').read_text().splitlines() if '==' in line}
    assert not [n for n in runtime + tests if n not in pins]


def test_package_xml_exec_depends_cover_the_runtime(setup_kwargs):
    """Every install_requires has its rosdep key as exec_depend (or depend) in package.xml."""
    root = ElementTree.parse(REPO_ROOT / 'package.xml').getroot()
    keys = {e.text.strip() for tag in ('exec_depend', 'depend') for e in root.findall(tag)}
    missing = [ROSDEP_KEY[_name(r)] for r in setup_kwargs['install_requires']
               if ROSDEP_KEY[_name(r)] not in keys]
    assert not missing, missing


def test_make_demo_installs_the_runtime_and_make_test_everything():
    """The demo target depends on the runtime stamp; test on the stamp that adds the rest."""
    text = (REPO_ROOT / 'Makefile').read_text()
    assert re.search(r'^demo: \$\(RUNTIME_STAMP\)$', text, re.M)
    assert re.search(r'^test: \$\(STAMP\)$', text, re.M)
    assert re.search(r'^\$\(STAMP\): \$\(RUNTIME_STAMP\) requirements-test.txt$', text, re.M)
    runtime_recipe = text.split('$(RUNTIME_STAMP): ', 1)[1].split('\n\n', 1)[0]
    assert '-r requirements.txt' in runtime_recipe
    assert 'requirements-test.txt' not in runtime_recipe
    test_recipe = text.split('$(STAMP): $(RUNTIME_STAMP)', 1)[1].split('\n\n', 1)[0]
    assert '-c constraints.txt -r requirements-test.txt' in test_recipe
