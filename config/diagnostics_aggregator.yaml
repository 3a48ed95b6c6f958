# diagnostic_aggregator configuration for the uavbc_ros nodes (docs/interfaces.md,
# "Diagnostics").  Every node publishes one DiagnosticStatus on the absolute /diagnostics,
# named by its fully qualified node name: /planner in the root namespace, /ub1/planner
# under /ub1.  The analyzers group the statuses by node role under "uavbc"; a fleet's UBs
# appear side by side in each group, told apart by their namespace.
#
#   ros2 run diagnostic_aggregator aggregator_node --ros-args \
#     --params-file config/diagnostics_aggregator.yaml
#   ros2 run rqt_robot_monitor rqt_robot_monitor      # reads /diagnostics_agg
analyzers:
  ros__parameters:
    path: uavbc
    planner:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Planner
      contains: ['/planner']
    backscatter_controller:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Backscatter controller
      contains: ['/backscatter_controller']
    channel_sim:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Channel (SIMULATED)
      contains: ['/channel_sim']
    vehicle_sim:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Vehicle (SIMULATED)
      contains: ['/vehicle_sim']
    setpoint_bridge:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Setpoint bridge
      contains: ['/setpoint_bridge']
    px4_bridge:
      type: diagnostic_aggregator/GenericAnalyzer
      path: PX4 bridge
      contains: ['/px4_bridge']
    recorder:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Recorder
      contains: ['/recorder']
