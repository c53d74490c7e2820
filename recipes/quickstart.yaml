# CI-sized planning run (seconds): a handful of pallet -> conveyor transfers over the paper's
# obstacle-height range. The evaluation meander is the paper's (see paper-ur5.yaml).
robot: ur5
seed: 0
scene:
  obstacle_height_m: [0.0, 1.0]
planning:
  planner: RRTConnect
  time_limit_s: 1.0
  queries: 4
  n_waypoints: 30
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
train:
  # CI-sized learning run (about a minute on 2 cores): the pool above, each path also timed at half
  # the joint velocity limit, a few hundred lock-step episodes with the plan preview.
  episodes: 480
  n_envs: 16
  workers: 2
  velocity_scalings: [1.0, 0.5]
  plan_preview: true
  time_reward: per_waypoint
  violation_penalty: 0.3
  drop_penalty: 3.0
  gamma: 0.9
  n_step: 3
  learning_starts: 64
  normalizer_episodes: 32
  updates_per_episode: 1.0
  target_update_every: 100
  epsilon_decay_episodes: 320
  checkpoint_every: 160
