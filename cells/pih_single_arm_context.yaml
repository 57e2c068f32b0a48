# Peg-in-hole, one arm, where the cell determines each failure's context and corrects it
# (issue 15, seed 000): cells/pih_single_arm.yaml's hardware, seed 000's policy. The peg goes
# straight down until 10 N; the `observe` skill takes a camera snapshot and the wrenches; the
# `failure_context` classifier (a pct forest with its feature recipe: the contact point and the
# peg's and the plate's mask features, models/pih_single_arm/pct_context/README.md) names the context, and the
# net (nets/pih_context.yaml) moves the peg by it and tries again. Errors: the hole displaced
# along x or y (seed 000's cases), 1..10 mm.
cell: pih_single_arm_context
bus:                              # Zenoh: peer mode on loopback, no router (docs/protocol.md §1)
  endpoint: tcp/127.0.0.1:7447
hardware:
  arms:
    - name: arm
      base_position: [-0.5, 0.0, -0.03]   # on the table the plate stands on
      base_yaw_deg: 0
      holds: peg
      home:                      # peg tip 40 mm above the plate
        position: [0.0, 0.0, 0.085]
        z_axis: [0, 0, -1]        # tool axis pointing down: insertion along world -z
        x_axis: [1, 0, 0]
  ft_sensors:
    - {name: wrist, mount: arm}       # between flange and hand
    - {name: fixture, mount: fixture} # between the table mount and the plate
  camera:
    name: camera
    width: 320
    height: 240
    fov_deg: 45
    eye: [0.30, 0.25, 0.29]
    target: [0.0, 0.0, 0.01]
    up: [0, 0, 1]
  sim:
    timestep: 0.001              # 1 kHz physics and impedance control
    solver_iterations: 10        # enough for 0.5 N on a 10 N press (tests), 15-30% faster than 20
    seed: 0
    friction: 0.3                # steel on steel, lubricated-ish
    peg: {shape: square, size: 0.030, length: 0.060, mass: 0.10, grasp_from_top: 0.015}
    hole: {clearance: 0.0004, chamfer: 0.0015, depth: 0.020}
    hole_part: {mount: fixture, size: [0.16, 0.16], thickness: 0.030, mass: 2.0, position: [0.0, 0.0, -0.03]}
    noise: {force_std: 0.4, torque_std: 0.0067}   # seed 002's sensor: about +-1.2 N, +-0.02 Nm
    sensor_batch: 10             # 1 kHz samples, 10 per message
    state_rate_hz: 100            # arm.state (protocol: >= 100 Hz)
    max_speed: 0.1               # ramp limits of the pose set-point
    max_angular_speed_deg: 45
    errors:                      # seed 000/001/002 experiments; all zero: nominal
      hole_offset_m: [0.0, 0.0]  # world x, y (or error_position: 0..7 at error_radius_m)
      grasp_offset_m: [0.0, 0.0, 0.0]          # TCP frame
      grasp_angle_offset_deg: [0.0, 0.0, 0.0]  # rotation vector, TCP frame
      bad_part: none             # none | oversize | bent
      randomize: {}              # e.g. {friction: [0.2, 0.4], clearance_m: [0.0002, 0.0005]}
    profiles:                    # cell run/collect --profile NAME; ranges and their sources: docs/sim.md
      nominal: {}                # nothing drawn: the cell as above
      realistic:                 # drawn per episode from its seed, uniform in [low, high]
        friction: [0.2, 0.5]
        restitution: [0.0, 0.2]
        clearance_m: [0.0003, 0.0005]
        fixture_offset_m: [-0.0005, 0.0005]
        grasp_offset_m: [-0.0005, 0.0005]
        grasp_angle_deg: [-1.0, 1.0]
        slip_force_n: [15.0, 30.0]
        slip_compliance_m_per_n: [0.00001, 0.00005]
        stiffness_scale: [0.8, 1.2]
        damping_scale: [0.8, 1.2]
        ft_bias_force_n: [-1.0, 1.0]
        ft_bias_torque_nm: [-0.02, 0.02]
        ft_drift_force_n_per_s: [-0.02, 0.02]
        ft_drift_torque_nm_per_s: [-0.0004, 0.0004]
        ft_scale_error: [-0.02, 0.02]
        ft_colored_force_n: [0.1, 0.4]
        ft_colored_torque_nm: [0.002, 0.006]
        ft_colored_tau_s: [0.01, 0.05]
        ft_latency_s: [0.001, 0.004]
        ft_jitter_s: [0.0, 0.002]
        camera_rgb_std: [1.0, 4.0]
        camera_depth_std_m: [0.0005, 0.002]
        light_azimuth_deg: [0.0, 360.0]    # the room's light: any side, 30-80 deg high, dimmer or brighter
        light_elevation_deg: [30.0, 80.0]
        light_ambient: [0.45, 0.7]
        light_diffuse: [0.25, 0.5]
      drifted:                   # "the same cell weeks later": shifted friction, a worn hole, sensor bias and gain moved one way
        friction: [0.4, 0.6]
        clearance_m: [0.0004, 0.0006]
        ft_bias_force_n: [0.5, 1.5]
        ft_bias_torque_nm: [0.01, 0.03]
        ft_scale_error: [-0.04, -0.01]
        ft_colored_force_n: [0.1, 0.4]
        ft_colored_torque_nm: [0.002, 0.006]

# -- the controller's part (docs/cells.md) ------------------------------------------------------
skills:                           # named skill instances the nets' places run
  approach: {type: move_max, params: {speed_mps: 0.02, f_max: 8.0, hold_n: 10.0, max_distance_m: 0.08, timeout_s: 15}}
  settle: {type: wait_stable, params: {min_s: 0.3, max_s: 1.5, window_s: 0.2}}
  observe: {type: observe, params: {camera: camera}}
  lift: {type: retract, params: {distance_m: 0.015}}
  shift: {type: move_to, params: {speed_mps: 0.02}}
  # the direction without the size: slide toward it pressing lightly until the rim drops away
  # (seed 002's lateral search, as the shipped cell's, reaching 12 mm: the campaign's errors go to 10)
  search: {type: lateral_search, params: {speed_mps: 0.004, max_distance_m: 0.012, press_n: 6.0, f_lateral: 12.0, drop_m: 0.001, after_drop_m: 0.0025}}
classifiers:                      # named classifier instances the guards call
  # seed 000's classes (the model's must be these; cell validate checks, and every path, level
  # and label a guard compares with): none / x, y -> x+, x-, y+, y- -> the error in mm
  failure_context:                # contact point + peg mask
    type: pct
    model: ../models/pih_single_arm/pct_context
    hierarchy: {none: , x: {x+: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10], x-: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]}, y: {y+: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10], y-: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]}}
  # the same forest on the contact point alone: swap it in when the camera is out (far less sure
  # of the magnitude: docs/results.md, seed 000)
  failure_context_ft:
    type: pct
    model: ../models/pih_single_arm/pct_context_ft
    hierarchy: {none: , x: {x+: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10], x-: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]}, y: {y+: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10], y-: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]}}
nets:
  main: nets/pih_context.yaml
paths:                            # the trained models live beside cells/ (docs/cells.md, paths)
  roots: [../models]
safety:
  force_limit_n: 120.0
  torque_limit_nm: 12.0
  stale_sensor_s: 2.0             # wall time; a loaded machine can stall the lock-stepped sim
run:
  cycles: 20
  seed: 0
  cycle_timeout_s: 60.0
  errors: {pattern: ring, radius_m: 0.006, directions: 4, jitter_m: 0.0}   # x+, y+, x-, y- at 6 mm
