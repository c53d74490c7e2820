# Mitsubishi Electric RV-7FL (paper Section V), URDF written from the catalogue kinematics:
# plants/rv7fl/README.md gives the sources and the estimates (inertias, efforts, accelerations).
name: rv7fl
urdf:
  file: rv7fl/rv7fl.urdf
joints: [J1, J2, J3, J4, J5, J6]
flange_frame: flange
limits:
  # Position and velocity limits: the catalogue's, in the URDF (velocity repeated here in rad/s:
  # 288, 321, 360, 337, 450, 720 deg/s). Acceleration: not published; estimated as full speed
  # reached in about 0.5 s (v_max / 0.5 s, rounded down to 0.5 rad/s^2). Effort: the URDF's estimate.
  velocity: [5.0265482, 5.6025069, 6.2831853, 5.8817596, 7.8539816, 12.5663706]
  acceleration: [10.0, 11.0, 12.5, 11.5, 15.5, 25.0]
# Tool pointing straight down (flange z = world -z), flange face at (0.50, 0, 0.30) m: elbow-up
# solution with J5 = 180 deg - J2 - J3 (J2, J3, J5 all pitch about y).
home: [0.0, 0.549488, 2.082777, 0.0, 0.509328, 0.0]
sensor:
  force_noise_std_n: 0.2      # the same 6-axis F/T sensor class as on the UR5
  torque_noise_std_nm: 0.005
  accel_noise_std_mps2: 0.2   # the paper's real accelerometer "has low responsiveness" and is noisy
  ft_cutoff_hz: 100.0
  accel_lag_s: 0.02
payload: payload.yaml
reach:
  from_frame: shoulder
  to_frame: wrist_center
level_tool:
  # Tool down with J4 = 0 and J5 = 180 deg - J2 - J3 (as at home); J1 and J6 (yaw) free.
  free: [J1, J2, J3, J6]
  dependent:
    J4: {offset_rad: 0.0}
    J5: {offset_rad: 3.141592653589793, coefficients: {J2: -1.0, J3: -1.0}}
