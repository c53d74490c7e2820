# The robust learned method `shear-budget` with its motion input-shaped (train.shaper: range, tuned at the
# nominal cup for the mass identified at rest) unless the first segment shows a stiff strut (train.stiffness_test), UR5, trained on the compliant FMU gripper with its
# parameters randomized per episode; a shorter training than robust-ur5.yaml (2 shared cores); evaluated on
# the rigid strut (eval.plant) and on the nominal FMU (the training plant, eval.both_plants), each against
# its own limit (oracle, oracle-compliant). The FMU alone: --set eval.plant.kind=fmu
# --set eval.plant.fmu=fmus/suction_gripper.fmu --set eval.both_plants=false; a cup-stiffness setting of the
# robustness sweep on top: --set eval.plant.parameters.stiffness_lateral=12000 (0.3 x; nominal 40000 N/m).
robot: ur5
seed: 0
scene:
  obstacle_height_m: [0.0, 1.0]
  start: {position_m: [0.40, 0.45, 0.30], spread_m: [0.15, 0.10, 0.0]}   # a pick anywhere over the pallet
  goal: {position_m: [0.40, -0.45, 0.35], spread_m: [0.12, 0.08, 0.0]}   # a place anywhere along the belt
planning:
  planner: RRTConnect
  tool_orientation: level  # the payload is carried level, as in paper-ur5.yaml
  queries: 20
  n_waypoints: 10
  # planning box: +-pi on every joint (the UR "joint_limited" convention), inside the URDF's +-2 pi
  joint_lower_rad: [-3.14159, -3.14159, -3.14159, -3.14159, -3.14159, -3.14159]
  joint_upper_rad: [3.14159, 3.14159, 3.14159, 3.14159, 3.14159, 3.14159]
timing:
  velocity_scaling: 1.0
  acceleration_scaling: 1.0
  grid_per_segment: 20
evaluation_path:
  height_m: 0.3
  points_xy_m: [[0.35, -0.30], [0.55, -0.30], [0.55, -0.15], [0.35, -0.15], [0.35, 0.00],
                [0.55, 0.00], [0.55, 0.15], [0.35, 0.15], [0.35, 0.30], [0.55, 0.30]]
  velocity_limit_rad_s: 3.14159
  acceleration_limit_rad_s2: 8.0
execution:
  feature_mask: [q, qd]    # as in paper-ur5.yaml: no joint angles or velocities in the observation
limits:
  violation_n: 15.0
  drop_n: 25.0
eval:
  # CI-sized evaluation on the meander: 20 masses drawn uniformly from 0-5 kg (seeded with the
  # recipe's seed) plus the paper's 4.89 kg case, every method on the same trials.
  trials: 20
  mass_range_kg: [0.0, 5.0]
  case_mass_kg: 4.89
  bin_width_kg: 0.5
  workers: 0               # processes; 0 = one per CPU core
  transfers: 0             # no held-out RRT transfers (not measured for this method yet)
  plant: {kind: pinocchio}  # the rigid strut
  both_plants: true         # and the training plant, the FMU (meander trials)
  methods: [original, shear-budget, speed-adjust, oracle, oracle-compliant]
plant:
  kind: fmu                  # training plant: the compliant suction cup (built from fmus/suction_gripper)
  fmu: fmus/suction_gripper.fmu
train:
  method: shear-budget       # per waypoint a shear budget, 0.9 ... 0.8 x 15 N, on the load identified at rest
  shaper: range              # ZV shapers at 0.3, 1 and 3 x the nominal cup stiffness, convolved
  stiffness_test: true       # after segment 0: a reading that follows the rigid prediction (from 2.5 kg) is a
                             # stiff strut; the rest is then timed unshaped at the full budget
  budget_fractions: [0.9, 0.875, 0.85, 0.825, 0.8]   # shaped and re-weighted against its rigid shear, constant 0.9 holds
                             # at 1.5-5 kg, 0.3-3 x stiffness (one run at 5 kg, nominal cup, half damping: 15.2 N);
                             # budgets up to 1.0 (faster on the rigid strut) let the policy violate on soft cups
  randomize:                 # per episode (recorded in train_log.parquet)
    stiffness_factor: [0.3, 3.0]
    damping_factor: [0.5, 2.0]
    friction_coefficient: [0.4, 0.6]
    force_noise_std_n: [0.1, 0.4]
    sensor_cutoff_hz: [50.0, 200.0]
    rigid_share: 0.2         # a fifth of the episodes on the rigid strut (the stiff limit)
  mass_range_kg: [0.0, 5.0]
  com_offset_max_m: [0.01, 0.01, 0.0]
  episodes: 800
  n_envs: 16
  workers: 2
  velocity_scalings: [1.0, 0.7, 0.5]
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
