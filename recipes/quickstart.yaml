# CI-sized planning run (seconds): a handful of pallet -> conveyor transfers over the paper's
# obstacle-height range. The evaluation meander is the paper's (see paper-ur5.yaml).
robot: ur5
seed: 0
scene:
  obstacle_height_m: [0.0, 1.0]
  start: {position_m: [0.40, 0.45, 0.30], spread_m: [0.15, 0.10, 0.0]}   # a pick anywhere over the pallet
  goal: {position_m: [0.40, -0.45, 0.35], spread_m: [0.12, 0.08, 0.0]}   # a place anywhere along the belt
planning:
  planner: RRTConnect
  tool_orientation: level  # the payload is carried level, as in paper-ur5.yaml
  queries: 8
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
  # recipe's seed) plus the paper's 4.89 kg case, every method on the same trials; and the 20 masses
  # on 4 held-out RRT transfers (never in a training pool; paper-ur5.yaml: 50).
  trials: 20
  mass_range_kg: [0.0, 5.0]
  case_mass_kg: 4.89
  bin_width_kg: 0.5
  transfers: 4
  workers: 0               # processes; 0 = one per CPU core
train:
  # CI-sized learning run (about a minute on 2 cores): the pool above, each path also timed at 70, 50
  # and 35 % of the joint velocity limit, 1500 lock-step episodes with the plan preview (the settings
  # of paper-ur5.yaml, on a smaller pool and a shorter schedule).
  episodes: 1500
  n_envs: 16
  workers: 2
  velocity_scalings: [1.0, 0.7, 0.5, 0.35]
  plan_preview: true
  time_reward: per_waypoint
  violation_penalty: 0.2
  drop_penalty: 2.0
  gamma: 0.9
  n_step: 3
  learning_starts: 64
  normalizer_episodes: 32
  updates_per_episode: 1.0
  target_update_every: 200
  epsilon_decay_episodes: 1000
  checkpoint_every: 500
