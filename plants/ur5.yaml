# Universal Robots UR5, from the example-robot-data package (found in site-packages, not copied).
name: ur5
urdf:
  package: example-robot-data
  path: robots/ur_description/urdf/ur5_robot.urdf
joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
flange_frame: tool0
limits:
  # Position limits: the URDF's (+-2 pi, elbow +-pi). Velocity and acceleration as in DESIGN.md's
  # calibration (pi rad/s, 8 rad/s^2). Effort: the URDF's (150 N m shoulder/elbow, 28 N m wrist).
  velocity: [3.14159, 3.14159, 3.14159, 3.14159, 3.14159, 3.14159]
  acceleration: [8.0, 8.0, 8.0, 8.0, 8.0, 8.0]
home: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
sensor:
  force_noise_std_n: 0.2      # typical 6-axis F/T (e.g. Robotiq FT 300: 0.1 N resolution, ~0.2 N noise)
  torque_noise_std_nm: 0.005
  accel_noise_std_mps2: 0.05
  ft_cutoff_hz: 100.0
  accel_lag_s: 0.005
payload: payload.yaml
reach:
  from_frame: shoulder_lift_joint
  to_frame: tool0
level_tool:
  # Tool down (sensor z = world -z) with the wrist compensating shoulder and elbow:
  # wrist_1 = -pi/2 - shoulder_lift - elbow, wrist_2 = -pi/2; pan and wrist_3 (yaw) free.
  free: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_3_joint]
  dependent:
    wrist_1_joint: {offset_rad: -1.5707963267948966, coefficients: {shoulder_lift_joint: -1.0, elbow_joint: -1.0}}
    wrist_2_joint: {offset_rad: -1.5707963267948966}
