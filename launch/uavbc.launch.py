"""Launch the uavbc_ros node set for one vehicle profile (simulated, or a real autopilot).

For users who have ROS 2 launch installed::

    ros2 launch uavbc_ros uavbc.launch.py [vehicle:=sim|mavros|ardupilot|px4]
        [namespace:=ub1] [use_sim_time:=true] [params_file:=/path/to/params.yaml]
        [bag_dir:=/path/to/new_bag]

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
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare
from uavbc_ros.core.execution.vehicle_profiles import get_profile, VEHICLES

PACKAGE = 'uavbc_ros'
#: The nodes of vehicle:=sim, the process set of ``uavbc mission``.
MISSION_NODES = ('planner', 'backscatter_controller', 'channel_sim', 'vehicle_sim')
#: The nodes that read ``pose`` whatever the profile (the profile adds its bridges).
POSE_READERS = ('planner', 'backscatter_controller', 'channel_sim')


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
    ]
    recorder = Node(package=PACKAGE, executable='recorder', name='recorder',
                    namespace=namespace, output='screen',
                    parameters=[params_file, sim_time, {'bag_dir': bag_dir}],
                    condition=IfCondition(PythonExpression(["'", bag_dir, "' != ''"])))
    return LaunchDescription(arguments + [OpaqueFunction(function=_profile_nodes), recorder])
