"""docs/interfaces.md, config/uavbc_ros.yaml and launch/uavbc.launch.py stay in sync."""

import ast
from pathlib import Path
import py_compile
import subprocess
import sys

import pytest
import rclpy
from uavbc_ros.commands.mission import MISSION_NODES
from uavbc_ros.core.config import Config, SCHEMA
from uavbc_ros.nodes.planner_node import NODE_PARAMETERS, PlannerNode
from uavbc_ros.nodes.ros_params import config_from_node
from uavbc_ros.nodes.vehicle_sim import VehicleSim
import yaml

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / 'docs' / 'interfaces.md'
PARAMS = REPO / 'config' / 'uavbc_ros.yaml'
LAUNCH = REPO / 'launch' / 'uavbc.launch.py'
CONTRACT_TOPICS = ('plan', 'schedule', 'diagnostics', 'pose', 'energy_j', 'delivered_bits',
                   'harvested_power_w', 'rate_bps', 'uplink_rate_bps', 'backscatter/command',
                   'setpoint/pose', 'setpoint/velocity', '/clock', 'lockstep/ack')


def test_generated_parameter_tables_and_yaml_are_up_to_date():
    done = subprocess.run([sys.executable, str(REPO / 'scripts' / 'gen_param_table.py'),
                           '--check'], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def test_doc_names_every_topic_key_and_parameter():
    text = DOC.read_text()
    for topic in CONTRACT_TOPICS:
        assert '`{}`'.format(topic) in text, topic
    for key in SCHEMA:
        assert '`{}`'.format(key) in text, key
    for name in NODE_PARAMETERS:
        assert '`{}`'.format(name) in text, name
    for field in ("label='tau_eta'", "label='slot'", "label='mode_eta_slot'",
                  '`layout.data_offset` | 3', 'uavbc_interfaces/Float64Stamped',
                  'uavbc_interfaces/BackscatterCommand', '`header.stamp`', '`plan_id`',
                  'Migration from the Float64 layouts'):
        assert field in text, field


def test_shipped_params_file_has_every_key_with_its_default():
    data = yaml.safe_load(PARAMS.read_text())
    shared = data['/**']['ros__parameters']
    defaults = Config.from_flat().flat()
    # the fleet lists are configuration keys only (an empty list has no ROS array type)
    assert set(shared) == {k for k, f in SCHEMA.items()
                           if f.kind not in ('xy_list', 'float_list')}
    for key, value in shared.items():
        assert value == defaults[key], key
        if SCHEMA[key].kind == 'float':
            assert isinstance(value, float), key  # DOUBLE parameters need float literals
    planner = data['/**/planner']['ros__parameters']
    assert planner == {name: spec.default for name, spec in NODE_PARAMETERS.items()}


def _context_with_params(path: Path) -> rclpy.Context:
    context = rclpy.Context()
    rclpy.init(context=context, args=['--ros-args', '--params-file', str(path)])
    return context


def test_params_file_loads_into_nodes_and_overrides_apply(tmp_path):
    data = yaml.safe_load(PARAMS.read_text())
    data['/**']['ros__parameters']['scenario.altitude_m'] = 7.5
    data['/**']['ros__parameters']['scenario.duration_s'] = 30  # an integer is accepted
    data['/**/planner']['ros__parameters']['replan.deviation_m'] = 3.5
    data['/**/vehicle_sim']['ros__parameters']['vehicle.wind_mps'] = [1.0, -2.0]
    path = tmp_path / 'params.yaml'
    path.write_text(yaml.safe_dump(data))
    context = _context_with_params(path)
    try:
        planner = PlannerNode(context=context, namespace='/params_file_test')
        vehicle = VehicleSim(context=context, namespace='/params_file_test')
        cfg = config_from_node(planner)
        assert cfg == Config.from_flat({'scenario.altitude_m': 7.5,
                                        'scenario.duration_s': 30.0})
        assert planner.get_parameter('replan.deviation_m').value == 3.5
        assert list(vehicle.get_parameter('vehicle.wind_mps').value) == [1.0, -2.0]
        assert vehicle.get_parameter('scenario.altitude_m').value == 7.5
        assert not vehicle.has_parameter('replan.deviation_m')
        vehicle.destroy_node()
        planner.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_launch_file_is_valid_and_matches_the_mission_runner(tmp_path):
    # Compile into tmp_path: a launch/__pycache__ would be installed by setup.py's glob.
    py_compile.compile(str(LAUNCH), cfile=str(tmp_path / 'launch.pyc'), doraise=True)
    tree = ast.parse(LAUNCH.read_text())
    names = {node.id for node in ast.walk(tree) if isinstance(node, ast.Name)}
    assert 'generate_launch_description' in {
        node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    assert 'LaunchDescription' in names
    consts = {node.value for node in ast.walk(tree) if isinstance(node, ast.Constant)}
    assert set(MISSION_NODES) <= consts
    assert 'uavbc_ros.yaml' in consts and 'recorder' in consts


@pytest.mark.parametrize('key', ['scenario.altitude_m', 'backscatter.eta_max'])
def test_doc_table_rows_carry_unit_and_range(key):
    row = next(line for line in DOC.read_text().splitlines()
               if line.startswith('| `{}` |'.format(key)))
    assert SCHEMA[key].range_text() in row
