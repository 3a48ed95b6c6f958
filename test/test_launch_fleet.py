"""launch/uavbc.launch.py with ``fleet_size:=K``: which nodes it starts, in which namespace.

``launch`` and ``launch_ros`` are not installable in this environment, so the file is
loaded against minimal stand-ins of the classes it uses (written into tmp_path), which
only record their arguments; the node list the launch file builds is then checked.
"""

import importlib.util
import sys

from package_info import REPO_ROOT
import pytest

STANDINS = {
    'launch/__init__.py': 'class LaunchDescription(list):\n    pass\n',
    'launch/actions.py': (
        'class DeclareLaunchArgument:\n'
        '    def __init__(self, name, default_value="", description=""):\n'
        '        self.name, self.default = name, default_value\n'
        'class OpaqueFunction:\n'
        '    def __init__(self, function):\n'
        '        self.function = function\n'),
    'launch/conditions.py': 'class IfCondition:\n    def __init__(self, *a):\n        pass\n',
    'launch/substitutions.py': (
        'VALUES = {}\n'
        'class LaunchConfiguration:\n'
        '    def __init__(self, name):\n'
        '        self.name = name\n'
        '    def perform(self, context):\n'
        '        return VALUES[self.name]\n'
        'class PathJoinSubstitution:\n    def __init__(self, *a):\n        pass\n'
        'class PythonExpression:\n    def __init__(self, *a):\n        pass\n'),
    'launch_ros/__init__.py': '',
    'launch_ros/actions.py': 'class Node:\n    def __init__(self, **kw):\n        self.kw = kw\n',
    'launch_ros/parameter_descriptions.py': (
        'class ParameterValue:\n    def __init__(self, *a, **k):\n        pass\n'),
    'launch_ros/substitutions.py': (
        'class FindPackageShare:\n    def __init__(self, *a):\n        pass\n'),
}


@pytest.fixture
def launch_file(tmp_path, monkeypatch):
    for name, text in STANDINS.items():
        path = tmp_path / name
        path.parent.mkdir(exist_ok=True)
        path.write_text(text)
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in list(sys.modules):
        if name.split('.')[0] in ('launch', 'launch_ros'):
            monkeypatch.delitem(sys.modules, name)
    spec = importlib.util.spec_from_file_location('uavbc_launch',
                                                  REPO_ROOT / 'launch' / 'uavbc.launch.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    values = sys.modules['launch.substitutions'].VALUES
    values.update({'vehicle': 'sim', 'namespace': '', 'params_file': 'p.yaml',
                   'use_sim_time': 'true', 'fleet_size': '1', 'config_file': ''})
    return module, values


def _table(nodes):
    out = []
    for node in nodes:
        ns = node.kw['namespace']
        params = {}
        for item in node.kw['parameters']:
            if isinstance(item, dict):
                params.update(item)
        out.append((node.kw['executable'], ns if isinstance(ns, str) else '<namespace>',
                    node.kw['name'], params))
    return out


def test_fleet_size_is_a_launch_argument(launch_file):
    module, _ = launch_file
    names = {a.name: a.default for a in module.generate_launch_description()
             if hasattr(a, 'default')}
    assert names['fleet_size'] == '1' and 'config_file' in names


def test_fleet_size_1_is_the_single_ub_node_set(launch_file):
    module, _ = launch_file
    table = _table(module._profile_nodes(None))
    assert [row[0] for row in table] == ['planner', 'backscatter_controller', 'channel_sim',
                                         'vehicle_sim']
    assert all(row[1] == '<namespace>' for row in table)


def test_fleet_size_2_one_fleet_planner_and_a_namespace_per_ub(launch_file, tmp_path):
    module, values = launch_file
    config = tmp_path / 'fleet.yaml'
    config.write_text('fleet:\n  start_xy_m: [[0, 0], [0, 30]]\n  end_xy_m: [[20, 0], '
                      '[20, 30]]\n')
    values.update({'fleet_size': '2', 'config_file': str(config)})
    table = _table(module._profile_nodes(None))
    assert table[0][:3] == ('fleet_planner', '', 'planner')
    assert table[0][3]['config_file'] == str(config) and table[0][3]['fleet.size'] == 2
    per_ub = {(row[1], row[0]): row[3] for row in table[1:]}
    assert set(per_ub) == {('ub{}'.format(k), exe) for k in (0, 1) for exe in
                           ('backscatter_controller', 'channel_sim', 'vehicle_sim')}
    assert per_ub[('ub0', 'vehicle_sim')]['scenario.start_xy_m'] == [0.0, 0.0]
    assert per_ub[('ub1', 'vehicle_sim')]['scenario.start_xy_m'] == [0.0, 30.0]


@pytest.mark.parametrize('size, text', [('0', 'fleet_size:=0'), ('two', 'fleet_size:=two')])
def test_a_bad_fleet_size_stops_the_launch_naming_it(launch_file, size, text):
    module, values = launch_file
    values['fleet_size'] = size
    with pytest.raises(RuntimeError, match=text):
        module._profile_nodes(None)


def test_a_bad_fleet_config_stops_the_launch_naming_the_key(launch_file, tmp_path):
    module, values = launch_file
    config = tmp_path / 'fleet.yaml'
    config.write_text('fleet:\n  start_xy_m: [[0, 0]]\n')
    values.update({'fleet_size': '2', 'config_file': str(config)})
    with pytest.raises(RuntimeError, match='fleet.start_xy_m'):
        module._profile_nodes(None)
