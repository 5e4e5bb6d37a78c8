# A telemetry map for a stack that names things differently (an example; tests/unit/test_ident_recovery.py
# writes and reads a log through it). value_SI = raw * unit * scale + offset.
signals:
  # gauge pressure in bar on the hydraulic controller's topics: + 1 atm for absolute
  - {signal: pressure, corner: fl, topic: /hyd/strut_fl/pressure, type: sensor_msgs/msg/FluidPressure, field: fluid_pressure, unit: bar, offset: 101325.0}
  - {signal: pressure, corner: fr, topic: /hyd/strut_fr/pressure, type: sensor_msgs/msg/FluidPressure, field: fluid_pressure, unit: bar, offset: 101325.0}
  - {signal: pressure, corner: rl, topic: /hyd/strut_rl/pressure, type: sensor_msgs/msg/FluidPressure, field: fluid_pressure, unit: bar, offset: 101325.0}
  - {signal: pressure, corner: rr, topic: /hyd/strut_rr/pressure, type: sensor_msgs/msg/FluidPressure, field: fluid_pressure, unit: bar, offset: 101325.0}
  # strut travel in mm, extension positive (hence scale -1), joints named susp_*
  - {signal: stroke, corner: fl, topic: /chassis/joint_states, type: sensor_msgs/msg/JointState, field: position, key: susp_front_left, unit: mm, scale: -1}
  - {signal: stroke, corner: fr, topic: /chassis/joint_states, type: sensor_msgs/msg/JointState, field: position, key: susp_front_right, unit: mm, scale: -1}
  - {signal: stroke, corner: rl, topic: /chassis/joint_states, type: sensor_msgs/msg/JointState, field: position, key: susp_rear_left, unit: mm, scale: -1}
  - {signal: stroke, corner: rr, topic: /chassis/joint_states, type: sensor_msgs/msg/JointState, field: position, key: susp_rear_right, unit: mm, scale: -1}
  # the INS publishes its IMU elsewhere
  - {signal: accel_z, topic: /ins/imu_raw, type: sensor_msgs/msg/Imu, field: linear_acceleration.z}
  - {signal: roll_rate, topic: /ins/imu_raw, type: sensor_msgs/msg/Imu, field: angular_velocity.x}
  - {signal: pitch_rate, topic: /ins/imu_raw, type: sensor_msgs/msg/Imu, field: angular_velocity.y}
