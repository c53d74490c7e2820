# Paper Section IV (simulation study), planning stage: UR5 (example-robot-data), the paper's cell
# (Fig. 5) with one obstacle between pallet and conveyor whose height is drawn from 0-1000 mm per
# transfer (III-D), RRT between tool-down points over the pallet and over the conveyor (III-C), and
# the evaluation meander of Fig. 6 (IV-A), which is never used in training.
robot: ur5
seed: 0
scene:
  pallet: {center_m: [0.40, 0.45, 0.075], size_m: [0.40, 0.30, 0.15]}
  conveyor: {center_m: [0.40, -0.45, 0.10], size_m: [0.80, 0.25, 0.20]}
  obstacle_center_xy_m: [0.45, 0.0]
  obstacle_size_xy_m: [0.30, 0.10]
  obstacle_height_m: [0.0, 1.0]
  # start and goal drawn per query: a pick anywhere over the pallet, a place anywhere along the belt
  start: {position_m: [0.40, 0.45, 0.30], yaw_rad: 0.0, spread_m: [0.15, 0.10, 0.0]}  # 15 cm above the pallet
  goal: {position_m: [0.40, -0.45, 0.35], yaw_rad: 0.0, spread_m: [0.12, 0.08, 0.0]}  # 15 cm above the belt
planning:
  planner: RRTConnect
  tool_orientation: level   # keep the suction-held object level (no gravity shear on the strut)
  max_checks: 20000         # collision checks per query (the most any of its 100 queries needs: 2.8 k)
  queries: 100
  n_waypoints: 10           # decisions about as far apart as on the meander (10 points)
  max_motion_step_m: 0.005   # no point of arm or payload moves more than 5 mm between checks
  verify_step_m: 0.001       # dense re-check of the executed spline
  # planning box: +-pi on every joint (the UR "joint_limited" convention), inside the URDF's +-2 pi
  joint_lower_rad: [-3.14159, -3.14159, -3.14159, -3.14159, -3.14159, -3.14159]
  joint_upper_rad: [3.14159, 3.14159, 3.14159, 3.14159, 3.14159, 3.14159]
  ik_restarts: 20
timing:
  velocity_scaling: 1.0
  acceleration_scaling: 1.0
  grid_per_segment: 20
evaluation_path:
  # Fig. 6: a serpentine of 10 points in the plane z = 0.3 m, x 0.35 <-> 0.55 m, y -0.3 ... 0.3 m.
  height_m: 0.3
  points_xy_m: [[0.35, -0.30], [0.55, -0.30], [0.55, -0.15], [0.35, -0.15], [0.35, 0.00],
                [0.55, 0.00], [0.55, 0.15], [0.35, 0.15], [0.35, 0.30], [0.55, 0.30]]
  yaw_rad: 0.0
  # pi rad/s and 8 rad/s^2: 3.12 s, payload centre of mass 5.8 m/s^2 peak per horizontal sensor axis,
  # |F_x|, |F_y| up to 14.6 N at 2.5 kg and 28.5 N at 4.89 kg (the paper's limit crossing and fall).
  velocity_limit_rad_s: 3.14159
  acceleration_limit_rad_s2: 8.0
execution:
  # Departure from the paper's inputs: joint angles and velocities are masked (zeroed). They tie the
  # policy to where in the cell the training transfers ran; the meander runs elsewhere.
  feature_mask: [q, qd]
limits:
  violation_n: 15.0
  drop_n: 25.0
eval:
  # Section IV-A: 50 masses drawn uniformly from 0-5 kg (seeded with the recipe's seed), centre of
  # gravity fixed, on the meander; plus the 4.89 kg case of Fig. 9. Tables per 0.5 kg (Figs. 7, 8).
  trials: 50
  mass_range_kg: [0.0, 5.0]
  case_mass_kg: 4.89
  bin_width_kg: 0.5
  transfers: 50            # held-out RRT transfers x the 50 masses, every method (never in a training pool)
  workers: 0               # processes; 0 = one per CPU core
train:
  # Section III-B/III-D, in minutes instead of 24 h: 6000 lock-step episodes on the pool above
  # (each RRT path also timed at 70, 50 and 35 % of the joint velocity limit, so that heavy payloads
  # get transfers whose shear comes from acceleration, like the meander's), payload 0-5 kg.
  # Departures from the paper (see evoplan_cli/learning/preview.py and env.py): the plan preview
  # after the 24 sensor features (per action: the shear the planner predicts for this segment and
  # the least for the next, their excess over the limit, the time cost), the time reward charged
  # per waypoint, and violations weighted 0.2 against it.
  episodes: 6000
  n_envs: 16
  workers: 2
  actors: true              # the workers run whole episodes on a copy of the network one round old while
                            # the learner takes its gradient steps (both cores busy); see train.actors
  velocity_scalings: [1.0, 0.7, 0.5, 0.35]
  plan_preview: true
  time_reward: per_waypoint
  violation_penalty: 0.2
  drop_penalty: 2.0
  gamma: 0.9
  n_step: 3
  updates_per_episode: 1.0
  target_update_every: 200
  epsilon_decay_episodes: 3000
  replay_episodes: 8000
  checkpoint_every: 2000
