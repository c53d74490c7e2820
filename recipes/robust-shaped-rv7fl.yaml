# The robust learned method `shear-budget` with its motion input-shaped (train.shaper: range) on the
# RV-7FL study of paper Section V (recipes/paper-rv7fl.yaml: the same cell, planning and timing), trained
# on the compliant FMU gripper with its parameters randomized per episode as in robust-shaped-ur5.yaml, then
# run in the weights study (1.25 ... 5.0 kg, five runs each) on the nominal FMU, each method against
# `original` (paper Fig. 11) and the compliant limit `oracle-compliant`. The rigid strut beside it:
# --set "eval.plant={kind: pinocchio}" (then the FMU, the training plant, is the study's `simulator`).
robot: rv7fl
seed: 0
scene:
  # the cell of paper-rv7fl.yaml (paper Fig. 5)
  pallet: {center_m: [0.40, 0.45, 0.075], size_m: [0.40, 0.30, 0.15]}
  conveyor: {center_m: [0.40, -0.45, 0.10], size_m: [0.80, 0.25, 0.20]}
  obstacle_center_xy_m: [0.45, 0.0]
  obstacle_size_xy_m: [0.30, 0.10]
  obstacle_height_m: [0.0, 1.0]
  start: {position_m: [0.40, 0.45, 0.30], yaw_rad: 0.0, spread_m: [0.15, 0.10, 0.0]}
  goal: {position_m: [0.40, -0.45, 0.35], yaw_rad: 0.0, spread_m: [0.12, 0.08, 0.0]}
planning:
  planner: RRTConnect
  tool_orientation: level    # the object is carried level, as in paper-rv7fl.yaml
  max_checks: 20000
  queries: 20                # as robust-shaped-ur5.yaml (paper-rv7fl: 100)
  n_waypoints: 10
  max_motion_step_m: 0.005
  verify_step_m: 0.001
  ik_restarts: 20
timing:
  velocity_scaling: 1.0
  acceleration_scaling: 0.5  # half the RV-7FL's joint accelerations, as in paper-rv7fl.yaml
  grid_per_segment: 20
evaluation_path:
  # the meander of paper-rv7fl.yaml (pi rad/s, 8 rad/s^2; 3.10 s)
  height_m: 0.3
  points_xy_m: [[0.35, -0.30], [0.55, -0.30], [0.55, -0.15], [0.35, -0.15], [0.35, 0.00],
                [0.55, 0.00], [0.55, 0.15], [0.35, 0.15], [0.35, 0.30], [0.55, 0.30]]
  yaw_rad: 0.0
  velocity_limit_rad_s: 3.14159
  acceleration_limit_rad_s2: 8.0
limits:
  violation_n: 15.0
  drop_n: 25.0
execution:
  rate_hz: 1000.0
  settle_s: 0.1
  # as paper-rv7fl.yaml: accelerometer, q and qd masked; shear-budget identifies the load at rest from
  # the raw F/T readings, which no mask hides
  feature_mask: [accel, q, qd]
plant:
  kind: fmu                  # training plant: the compliant suction cup (built from fmus/suction_gripper)
  fmu: fmus/suction_gripper.fmu
train:
  method: shear-budget       # per waypoint a shear budget, 0.9 ... 0.8 x 15 N, on the load identified at rest
  shaper: range              # ZV shapers at 0.3, 1 and 3 x the nominal cup stiffness, convolved
  budget_fractions: [0.9, 0.875, 0.85, 0.825, 0.8]   # as robust-shaped-ur5.yaml
  randomize:                 # per episode (recorded in train_log.parquet), as robust-shaped-ur5.yaml
    stiffness_factor: [0.3, 3.0]
    damping_factor: [0.5, 2.0]
    friction_coefficient: [0.4, 0.6]
    force_noise_std_n: [0.1, 0.4]
    sensor_cutoff_hz: [50.0, 200.0]
    rigid_share: 0.2
  mass_range_kg: [0.0, 5.0]
  com_offset_max_m: [0.01, 0.01, 0.0]
  episodes: 800              # as robust-shaped-ur5.yaml (paper-rv7fl: 6000)
  n_envs: 16
  workers: 2
  velocity_scalings: [0.6, 0.45, 0.3, 0.2]   # as paper-rv7fl.yaml
  time_reward: per_waypoint
  violation_penalty: 1.0
  drop_penalty: 5.0
  gamma: 0.9
  n_step: 3
  learning_starts: 64
  updates_per_episode: 1.0
  target_update_every: 200
  epsilon_decay_episodes: 500
  checkpoint_every: 200
eval:
  plant:
    kind: fmu                # the "real machine" of paper-rv7fl.yaml, nominal parameters
    fmu: fmus/suction_gripper.fmu
  weights:
    masses_kg: [1.25, 1.75, 2.25, 2.75, 3.25, 3.75, 4.25, 4.75, 5.0]
    repeats: 5
    weight_kg: 0.5
    methods: [original, shear-budget, speed-adjust, oracle-compliant, oracle]
  workers: 0                 # processes; 0 = one per CPU core
