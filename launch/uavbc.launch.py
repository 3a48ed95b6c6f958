"""Launch the uavbc_ros node set for one vehicle profile (simulated, or a real autopilot).

For users who have ROS 2 launch installed::

    ros2 launch uavbc_ros uavbc.launch.py [vehicle:=sim|mavros|ardupilot|px4]
        [namespace:=ub1] [use_sim_time:=true] [params_file:=/path/to/params.yaml]
        [bag_dir:=/path/to/new_bag] [fleet_size:=2] [config_file:=/path/to/config.yaml]

``vehicle:=sim`` (the default) is the equivalent of ``uavbc mission`` (same four processes,
same parameters file format, optional ``recorder``) minus the /clock source: with
``use_sim_time:=true`` another process must publish /clock, otherwise the mission runs in
real time.  The other profiles replace ``vehicle_sim`` by the bridge node(s) of that
autopilot and give every node that reads ``pose`` the autopilot's pose topic, frame and
QoS; the table is :mod:`uavbc_ros.core.execution.vehicle_profiles` (also used by ``uavbc mission
--vehicle``), the step-by-step use is in ``docs/autopilots.md``.  An unknown profile stops
the launch with the list of the allowed ones.  ``launch`` and ``launch_ros`` are not
installable in this project's environment, so this file cannot be run here; the tests only
check that it is valid Python, lint-clean and built from the profile table.

``fleet_size:=K`` (default 1: the node set above, every topic name unchanged) launches a
fleet as ``uavbc mission --set fleet.size=K`` does: one ``fleet_planner`` (node name
``planner``, in ``namespace``) that plans the K UBs jointly from ``config_file`` (the
``fleet.*`` lists are configuration keys, not ROS parameters) and publishes ``ub<k>/plan``
and ``ub<k>/schedule``, and per UB the controller, channel and vehicle nodes of the profile
in namespace ``<namespace>/ub<k>``; with ``vehicle:=sim`` each ``vehicle_sim`` starts at
its UB's q_I (``fleet.start_xy_m``, or the default placement).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare
from uavbc_ros.core.config import ConfigError, load_config
from uavbc_ros.core.execution.vehicle_profiles import get_profile, VEHICLES
from uavbc_ros.core.fleet.scenario import FleetScenario

PACKAGE = 'uavbc_ros'
#: The nodes of vehicle:=sim, the process set of ``uavbc mission``.
MISSION_NODES = ('planner', 'backscatter_controller', 'channel_sim', 'vehicle_sim')
#: The nodes that read ``pose`` whatever the profile (the profile adds its bridges).
POSE_READERS = ('planner', 'backscatter_controller', 'channel_sim')
#: The planner executable of a fleet (fleet_size:=K > 1; node name ``planner``).
FLEET_PLANNER = 'fleet_planner'


def _profile_nodes(context, *args, **kwargs):
    """Nodes of the ``vehicle`` profile (evaluated when the launch arguments are known)."""
    name = LaunchConfiguration('vehicle').perform(context)
    try:
        profile = get_profile(name)
    except ValueError as err:
        raise RuntimeError('vehicle:={}: {}'.format(name, err)) from None
    namespace = LaunchConfiguration('namespace')
    params_file = LaunchConfiguration('params_file')
    sim_time = {'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'),
                                               value_type=bool)}
    pose = profile.pose_arguments()
    size_text = LaunchConfiguration('fleet_size').perform(context)
    try:
        size = int(size_text)
    except ValueError:
        size = 0
    if size < 1:
        raise RuntimeError('fleet_size:={}: must be an integer >= 1'.format(size_text))
    if size > 1:
        return _fleet_nodes(context, profile, size, params_file, sim_time)
    nodes = [Node(package=PACKAGE, executable=exe, name=exe, namespace=namespace,
                  parameters=[params_file, sim_time, dict(pose.params)],
                  remappings=list(pose.remaps.items()), output='screen')
             for exe in POSE_READERS]
    for spec in profile.vehicle_nodes:
        nodes.append(Node(package=PACKAGE, executable=spec.executable, name=spec.executable,
                          namespace=namespace,
                          parameters=[params_file, sim_time, dict(spec.params)],
                          remappings=list(spec.remaps.items()), output='screen'))
    return nodes


def _fleet_nodes(context, profile, size: int, params_file, sim_time) -> list:
    """One fleet planner and, per UB, the profile's nodes in namespace ``ub<k>``."""
    root = LaunchConfiguration('namespace').perform(context).strip('/')
    config_file = LaunchConfiguration('config_file').perform(context)
    try:
        cfg = load_config(config_file or None, sets=['fleet.size={}'.format(size)])
        fleet = FleetScenario.from_config(cfg)
    except ConfigError as err:
        raise RuntimeError(str(err)) from None
    pose = profile.pose_arguments()
    nodes = [Node(package=PACKAGE, executable=FLEET_PLANNER, name='planner',
                  namespace=root, output='screen',
                  parameters=[params_file, sim_time, {'config_file': config_file,
                                                      'fleet.size': size}])]
    for k, ub in enumerate(fleet.ubs):
        ns = '/'.join(part for part in (root, 'ub{}'.format(k)) if part)
        for exe in POSE_READERS[1:]:
            nodes.append(Node(package=PACKAGE, executable=exe, name=exe, namespace=ns,
                              parameters=[params_file, sim_time, dict(pose.params)],
                              remappings=list(pose.remaps.items()), output='screen'))
        for spec in profile.vehicle_nodes:
            params = dict(spec.params)
            if spec.executable == 'vehicle_sim':
                params['scenario.start_xy_m'] = [float(v) for v in ub.start_xy_m]
            nodes.append(Node(package=PACKAGE, executable=spec.executable,
                              name=spec.executable, namespace=ns,
                              parameters=[params_file, sim_time, params],
                              remappings=list(spec.remaps.items()), output='screen'))
    return nodes


def generate_launch_description():
    """Return the launch description of one UB (all nodes in ``namespace``)."""
    namespace = LaunchConfiguration('namespace')
    params_file = LaunchConfiguration('params_file')
    bag_dir = LaunchConfiguration('bag_dir')
    sim_time = {'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'),
                                               value_type=bool)}
    arguments = [
        DeclareLaunchArgument('vehicle', default_value='sim',
                              description='vehicle profile: ' + ' | '.join(VEHICLES)),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of this UB (topics are relative)'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='follow /clock instead of the system clock'),
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution([FindPackageShare(PACKAGE), 'config',
                                                'uavbc_ros.yaml']),
            description='ros__parameters file for every node'),
        DeclareLaunchArgument('bag_dir', default_value='',
                              description='record the mission into this new bag directory'),
        DeclareLaunchArgument('fleet_size', default_value='1',
                              description='number K of UBs (K > 1: one fleet planner, the '
                                          'UB nodes in namespaces ub0, ub1, ...)'),
        DeclareLaunchArgument('config_file', default_value='',
                              description='configuration YAML of the fleet (fleet.* lists)'),
    ]
    recorder = Node(package=PACKAGE, executable='recorder', name='recorder',
                    namespace=namespace, output='screen',
                    parameters=[params_file, sim_time, {'bag_dir': bag_dir}],
                    condition=IfCondition(PythonExpression(["'", bag_dir, "' != ''"])))
    return LaunchDescription(arguments + [OpaqueFunction(function=_profile_nodes), recorder])
