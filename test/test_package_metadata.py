"""Package metadata: package.xml, setup.py, setup.cfg, the installed scripts and ``uavbc``.

These are the facts ``colcon build`` and ``ros2 run`` on a ROS 2 Jazzy machine rely on,
plus the rule that ``uavbc --help`` lists only subcommands that exist (no stubs).
"""

import ast
import configparser
import importlib
import os
from pathlib import Path
import re
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

from package_info import node_entry_points, PACKAGE_NAME, recorded_setup_kwargs, REPO_ROOT
import pytest
from uavbc_ros import cli

VENV_BIN = Path(sys.executable).parent
REQUIRED_DEPENDS = ('rclpy', 'nav_msgs', 'geometry_msgs', 'std_msgs', 'sensor_msgs',
                    'diagnostic_msgs', 'std_srvs')
# Top-level Python modules that are ROS 2 packages (need a package.xml dependency).
ROS_MODULE = re.compile(r'^(rclpy|ament_index_python|launch|launch_ros|.*_msgs|.*_srvs|'
                        r'.*_interfaces)$')


def _manifest() -> ElementTree.Element:
    return ElementTree.parse(REPO_ROOT / 'package.xml').getroot()


def _depends(*tags: str) -> set:
    root = _manifest()
    return {e.text.strip() for tag in tags for e in root.findall(tag)}


@pytest.fixture(scope='module')
def setup_kwargs():
    """Keyword arguments setup.py passes to setuptools.setup()."""
    return recorded_setup_kwargs()


def _console_scripts(setup_kwargs) -> dict:
    scripts = {}
    for line in setup_kwargs['entry_points']['console_scripts']:
        name, target = (part.strip() for part in line.split('='))
        assert name not in scripts, 'console script {} declared twice'.format(name)
        scripts[name] = target
    return scripts


# --- package.xml ---------------------------------------------------------------------------

def test_package_xml_format_3_ament_python():
    """package.xml is format 3, names the package and builds with ament_python."""
    root = _manifest()
    assert root.tag == 'package' and root.get('format') == '3'
    assert root.findtext('name') == PACKAGE_NAME
    assert root.findtext('export/build_type') == 'ament_python'
    assert root.findtext('description').strip()
    assert root.findtext('license').strip()
    assert root.find('maintainer').get('email')


def test_package_xml_depends_on_the_ros_interfaces():
    """The package depends on rclpy and the message/service packages of the topic contract."""
    missing = sorted(set(REQUIRED_DEPENDS) - _depends('depend'))
    assert not missing, missing
    tests = _depends('test_depend')
    assert {'ament_flake8', 'ament_pep257', 'python3-pytest'} <= tests


def _imported_top_level_modules(*folders: str) -> dict:
    found = {}
    for path in sorted(p for folder in folders for p in (REPO_ROOT / folder).rglob('*.py')):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                found.setdefault(name.split('.')[0], set()).add(
                    str(path.relative_to(REPO_ROOT)))
    return found


@pytest.mark.slow
def test_every_imported_ros_package_is_declared_and_installable():
    """Each ROS package the code imports is in package.xml and in requirements.txt.

    The project's own message packages (``interfaces/``) are built from source by
    ``scripts/build_interfaces.py`` instead of coming from a wheel.
    """
    declared = _depends('depend', 'exec_depend', 'build_depend')
    requirements = {re.split(r'[\[=<> ]', line.strip())[0].lower()
                    for line in (REPO_ROOT / 'requirements.txt').read_text().splitlines()
                    if line.strip() and not line.startswith('#')}
    problems = []
    for module, users in sorted(_imported_top_level_modules(PACKAGE_NAME).items()):
        if not ROS_MODULE.match(module):
            continue
        if module not in declared:
            problems.append('{} (imported by {}) is not a package.xml dependency'.format(
                module, sorted(users)))
        if (REPO_ROOT / 'interfaces' / module / 'package.xml').is_file():
            continue    # the project's own message package, built by make venv
        wheel = 'ros-jazzy-' + module.replace('_', '-')
        if wheel not in requirements:
            problems.append('{} (imported by {}) needs {} in requirements.txt'.format(
                module, sorted(users), wheel))
    assert not problems, '\n'.join(problems)


def test_launch_file_dependencies_declared():
    """The launch files' ROS imports (launch, launch_ros) are exec_depends of the package."""
    declared = _depends('depend', 'exec_depend')
    modules = {m for m in _imported_top_level_modules('launch') if ROS_MODULE.match(m)}
    assert modules <= declared, sorted(modules - declared)


def test_versions_agree(setup_kwargs):
    """package.xml and setup.py carry the same version."""
    assert setup_kwargs['name'] == PACKAGE_NAME
    assert setup_kwargs['version'] == _manifest().findtext('version')


# --- setup.cfg and setup.py ----------------------------------------------------------------

def test_setup_cfg_script_dirs():
    """Scripts go to lib/uavbc_ros, where ``ros2 run uavbc_ros <exe>`` looks."""
    parser = configparser.ConfigParser()
    parser.read(REPO_ROOT / 'setup.cfg')
    assert parser.get('develop', 'script_dir') == '$base/lib/' + PACKAGE_NAME
    assert parser.get('install', 'install_scripts') == '$base/lib/' + PACKAGE_NAME


def test_setup_py_installs_marker_manifest_config_and_launch(setup_kwargs):
    """data_files: ament index marker, package.xml, config/ (YAML, RViz, Foxglove), launch/."""
    data_files = {dest: sorted(files) for dest, files in setup_kwargs['data_files']}
    assert data_files['share/ament_index/resource_index/packages'] == \
        ['resource/' + PACKAGE_NAME]
    assert (REPO_ROOT / 'resource' / PACKAGE_NAME).is_file()
    assert 'package.xml' in data_files['share/' + PACKAGE_NAME]
    configs = sorted('config/' + p.name for pattern in ('*.yaml', '*.rviz', '*.json')
                     for p in (REPO_ROOT / 'config').glob(pattern))
    assert {'config/uavbc.rviz', 'config/foxglove_layout.json'} <= set(configs)
    assert 'config/default.yaml' in configs
    assert data_files['share/{}/config'.format(PACKAGE_NAME)] == configs
    launch = sorted('launch/' + p.name for p in (REPO_ROOT / 'launch').glob('*')
                    if p.is_file())
    assert data_files['share/{}/launch'.format(PACKAGE_NAME)] == launch
    assert PACKAGE_NAME in setup_kwargs['packages']
    assert 'test' not in setup_kwargs['packages']


def test_console_scripts_are_uavbc_and_the_nodes(setup_kwargs):
    """console_scripts = ``uavbc`` plus NODE_ENTRY_POINTS, each resolving to a callable."""
    scripts = _console_scripts(setup_kwargs)
    expected = dict(node_entry_points(), uavbc='uavbc_ros.cli:main')
    assert scripts == expected
    for name, target in scripts.items():
        module_name, func_name = target.split(':')
        assert module_name.startswith(PACKAGE_NAME + '.'), name
        func = getattr(importlib.import_module(module_name), func_name, None)
        assert callable(func), '{} -> {} is not a function'.format(name, target)


def test_venv_has_every_console_script(setup_kwargs):
    """The set-up (``make venv``) left every console script in the venv's bin/."""
    missing = [n for n in _console_scripts(setup_kwargs) if not (VENV_BIN / n).is_file()]
    assert not missing, 'not in {}: {} (re-run make venv)'.format(VENV_BIN, missing)


# --- the uavbc command line ----------------------------------------------------------------

def _uavbc(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, COLUMNS='200')
    return subprocess.run([str(VENV_BIN / 'uavbc'), *args], capture_output=True, text=True,
                          env=env, cwd=REPO_ROOT, timeout=120)


def _listed_subcommands(help_text: str) -> list:
    """Names in the COMMAND block of the top-level help."""
    lines = help_text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip() == 'COMMAND')
    names = []
    for line in lines[start + 1:]:
        if not line.strip() or not line.startswith(' '):
            break
        match = re.match(r'^ {4}(\S+)', line)
        if match:
            names.append(match.group(1))
    return names


def test_uavbc_help_lists_exactly_the_registered_subcommands():
    """``uavbc --help`` exits 0 and lists every registered subcommand and nothing else."""
    proc = _uavbc('--help')
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith('usage: uavbc')
    assert sorted(_listed_subcommands(proc.stdout)) == sorted(cli.SUBCOMMANDS)


def test_uavbc_without_command_is_a_usage_error():
    """No subcommand: help text and exit status 2 (EXIT_USAGE); unknown ones likewise."""
    proc = _uavbc()
    assert proc.returncode == cli.EXIT_USAGE
    assert 'usage: uavbc' in proc.stdout
    proc = _uavbc('no-such-command')
    assert proc.returncode == cli.EXIT_USAGE
    assert 'Traceback' not in proc.stderr


@pytest.mark.parametrize('name', sorted(cli.SUBCOMMANDS))
def test_each_subcommand_has_help_and_a_real_module(name, capsys):
    """Each registered subcommand's module defines add_arguments and run; --help exits 0."""
    module_name, help_text = cli.SUBCOMMANDS[name]
    module = importlib.import_module(module_name)
    assert callable(getattr(module, 'add_arguments', None)), module_name
    assert callable(getattr(module, 'run', None)), module_name
    assert help_text.strip()
    # In-process (the top-level test above runs the real executable): same parser, faster.
    with pytest.raises(SystemExit) as exit_info:
        cli.main([name, '--help'])
    assert exit_info.value.code in (0, None)
    assert capsys.readouterr().out.startswith('usage: uavbc ' + name)
