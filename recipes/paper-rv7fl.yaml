# Paper Section V (real-machine study): the policy is learned in simulation on the Mitsubishi RV-7FL
# (Pinocchio, rigid strut) with the accelerometer features masked, then run on "the real machine":
# the vendor gripper FMU (fmus/suction_gripper: compliant suction cup, F/T sensor dynamics, seal
# failure) with weights on the tool, 1.25 ... 5.0 kg, five runs each. The same runs on the training
# plant give the sim-to-real gap. `evoplan run recipes/paper-rv7fl.yaml` builds the FMU if needed,
# plans, trains, runs the study on both plants and writes runs/paper-rv7fl/report.md.
robot: rv7fl
seed: 0
scene:
  # The cell of Section IV (paper Fig. 5). It suits the RV-7FL: at start and goal the wrist centre is
  # 0.60 m from the shoulder (reach 0.908 m), and with the obstacle anywhere in 0-1000 mm all 100
  # planning queries succeed (level tool, drawn points: median solve 0.11 s, `evoplan plan recipes/paper-rv7fl.yaml`).
  pallet: {center_m: [0.40, 0.45, 0.075], size_m: [0.40, 0.30, 0.15]}
  conveyor: {center_m: [0.40, -0.45, 0.10], size_m: [0.80, 0.25, 0.20]}
  obstacle_center_xy_m: [0.45, 0.0]
  obstacle_size_xy_m: [0.30, 0.10]
  obstacle_height_m: [0.0, 1.0]
  # start and goal drawn per query, as in paper-ur5.yaml: a pick over the pallet, a place along the belt
  start: {position_m: [0.40, 0.45, 0.30], yaw_rad: 0.0, spread_m: [0.15, 0.10, 0.0]}  # 15 cm above the pallet
  goal: {position_m: [0.40, -0.45, 0.35], yaw_rad: 0.0, spread_m: [0.12, 0.08, 0.0]}  # 15 cm above the belt
planning:
  planner: RRTConnect
  tool_orientation: level    # the object is carried level (plants/rv7fl.yaml level_tool: J4 = 0, J5 = pi - J2 - J3)
  max_checks: 20000          # collision checks per query (the most any of its 100 queries needs: 4.1 k)
  queries: 100
  n_waypoints: 10           # decisions about as far apart as on the meander, as in paper-ur5.yaml
  max_motion_step_m: 0.005
  verify_step_m: 0.001
  ik_restarts: 20            # planning box: the RV-7FL's own joint ranges (plants/rv7fl.yaml)
timing:
  # Training transfers at half the RV-7FL's joint accelerations (5-12.5 rad/s^2): its own limits are
  # 1.25-3 times the meander's 8 rad/s^2 and make RRT transfers whose shear the meander never shows
  # (with 1.0, and velocity scalings up to 1.0, the policy violated and dropped on the heavy masses).
  velocity_scaling: 1.0
  acceleration_scaling: 0.5
  grid_per_segment: 20
evaluation_path:
  # The meander of Section IV (paper Fig. 6, "the same trajectory"), in reach of the RV-7FL around its
  # home (0.5, 0, 0.3) m. Timed with the Section IV limits, pi rad/s and 8 rad/s^2 (the RV-7FL's own
  # are 10-25 rad/s^2): 3.10 s, 5.3 N/kg peak shear on the rigid strut. On the FMU, whose compliant cup
  # rings at 14-28 Hz, the original motion's peak shear crosses 15 N at 2.2 kg (13.5 N at 2.0 kg,
  # 15.5 N at 2.25 kg) like the paper's real machine (forces part above 2.25 kg); on the rigid strut at
  # 2.85 kg. 7.5 rad/s^2 would move the FMU crossing to 2.3 kg.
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
  # the paper stopped feeding the slow real accelerometer (V-A); q and qd masked as in paper-ur5.yaml
  feature_mask: [accel, q, qd]
plant:
  kind: pinocchio            # training: the rigid strut on the Pinocchio RV-7FL
train:
  # The learning stage's settings of recipes/paper-ur5.yaml (the paper: "the same settings as used
  # for UR5"): 6000 lock-step episodes, the plan preview, the time reward charged per waypoint,
  # violations weighted 0.2; each RRT path timed at 60, 45, 30 and 20 % of the RV-7FL's joint
  # velocity limits (3-7.5 rad/s at 60 %: about the meander's pi rad/s and below).
  episodes: 6000
  n_envs: 16
  workers: 2
  velocity_scalings: [0.6, 0.45, 0.3, 0.2]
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
eval:
  plant:
    kind: fmu                # the "real machine": built from fmus/suction_gripper if missing or stale
    fmu: fmus/suction_gripper.fmu
  weights:
    # 1.25 kg, then 0.5 kg weights: the paper's "number of weights" 0, 1, ..., 7 and 7.5 (5.0 kg)
    masses_kg: [1.25, 1.75, 2.25, 2.75, 3.25, 3.75, 4.25, 4.75, 5.0]
    repeats: 5               # five runs per mass, each with its own sensor-noise seed
    weight_kg: 0.5
    methods: [original, proposed, oracle]
  workers: 0                 # processes; 0 = one per CPU core
