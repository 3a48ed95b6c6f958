# Realistic multirotor profile for uavbc_ros: the default scenario (config/default.yaml)
# with the flight limits of a stock PX4 / ArduPilot multicopter, so that the plan is one
# the autopilot's position controller can follow.  Use it as
#   uavbc plan --config config/multirotor.yaml
#   uavbc mission --config config/multirotor.yaml --param vehicle.max_accel_mps2=2.5
# (vehicle_sim's own limit, vehicle.max_accel_mps2, is a node parameter, not a config key).
# Every value below is the smaller of the two autopilots' stock defaults, with its source
# (PX4-Autopilot main, ArduPilot master; checked 2026-12-23).  Keys not given here keep the
# values of config/default.yaml.

scenario:
  # Horizontal speed limit V_max [m/s]: ArduPilot WPNAV_SPEED default 1000 cm/s
  # (libraries/AC_WPNav/AC_WPNav.cpp, WPNAV_WP_SPEED_CMS 1000.0f).  PX4's absolute limit
  # MPC_XY_VEL_MAX is 12 m/s (src/modules/mc_pos_control/
  # multicopter_position_control_limits_params.c); its mission cruise speed MPC_XY_CRUISE
  # is 5 m/s (multicopter_autonomous_params.c).  10 m/s is within both limits.
  max_speed_mps: 10.0
  # Horizontal acceleration a_max [m/s^2]: ArduPilot WPNAV_ACCEL default 250 cm/s^2
  # (libraries/AC_WPNav/AC_WPNav.h, WPNAV_ACCELERATION_MS 2.5); PX4 MPC_ACC_HOR default
  # 3 m/s^2 (src/modules/mc_pos_control/multicopter_autonomous_params.c; the absolute
  # MPC_ACC_HOR_MAX is 5 m/s^2).  The jerk limits (PX4 MPC_JERK_AUTO 4 m/s^3, ArduPilot
  # POSCONTROL_JERK_NE_MSSS 5 m/s^3) are not modelled: vehicle_sim switches its
  # acceleration at once, a real vehicle ramps it (0 to 2.5 m/s^2 in about 0.6 s) and
  # rounds each corner a little more.
  max_accel_mps2: 2.5
  # Slot length delta_t [s]: 0.5 s as in config/default.yaml (the acceleration limit is
  # enforced on this grid: |q_{n+1} - 2 q_n + q_{n-1}| <= a_max slot_s^2, docs/model.md D11).
  slot_s: 0.5
