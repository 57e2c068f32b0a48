# Peg-in-hole, two arms (seed 002's dual-arm setup): one Panda holds the peg, the other holds
# the part with the hole; each has a wrist F/T sensor. Insertion along world +y; the error
# plane is x-z, as in seed 002. Units: metres, kilograms, degrees. World frame: z up, origin
# at the centre of the hole's opening in the home pose. TCP as in docs/protocol.md.
cell: pih_dual_arm
bus:                              # Zenoh: peer mode on loopback, no router (docs/protocol.md §1)
  endpoint: tcp/127.0.0.1:7448
hardware:
  arms:
    - name: peg_arm
      base_position: [0.0, -0.57, -0.62]
      base_yaw_deg: 90
      holds: peg
      home:                      # peg tip 30 mm before the hole
        position: [0.0, -0.075, 0.0]
        z_axis: [0, 1, 0]
        x_axis: [1, 0, 0]
    - name: hole_arm
      base_position: [0.0, 0.53, -0.62]
      base_yaw_deg: -90
      holds: hole_part
      home:                      # the part's back face 10 mm beyond the TCP, opening at y = 0
        position: [0.0, 0.04, 0.0]
        z_axis: [0, -1, 0]
        x_axis: [1, 0, 0]
  ft_sensors:
    - {name: peg_wrist, mount: peg_arm}
    - {name: hole_wrist, mount: hole_arm}
  camera:
    name: camera
    width: 320
    height: 240
    fov_deg: 45
    eye: [0.35, -0.10, 0.20]
    target: [0.0, 0.0, 0.0]
    up: [0, 0, 1]
  sim:
    timestep: 0.001
    solver_iterations: 10        # enough for 0.5 N on a 10 N press (tests), 15-30% faster than 20
    seed: 0
    friction: 0.3
    peg: {shape: square, size: 0.030, length: 0.060, mass: 0.10, grasp_from_top: 0.015}
    hole: {clearance: 0.0004, chamfer: 0.0015, depth: 0.020}
    hole_part: {mount: hole_arm, size: [0.07, 0.07], thickness: 0.030, mass: 0.3, standoff: 0.01}
    noise: {force_std: 0.4, torque_std: 0.0067}
    sensor_batch: 10
    state_rate_hz: 100            # arm.state (protocol: >= 100 Hz)
    max_speed: 0.1
    max_angular_speed_deg: 45
    errors:
      hole_offset_m: [0.0, 0.0]  # in the hole plane: [world x, world z]
      grasp_offset_m: [0.0, 0.0, 0.0]
      grasp_angle_offset_deg: [0.0, 0.0, 0.0]
      bad_part: none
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
# The peg arm moves along world +y into the part the hole arm holds; the error plane is x-z
# (seed 002's frame), so every contact skill gets approach: +y and plane_x: +x.
skills:
  approach: {type: move_max, arm: peg_arm, params: {approach: "+y", speed_mps: 0.02, f_max: 8.0, hold_n: 10.0, max_distance_m: 0.08, timeout_s: 15}}
  settle: {type: wait_stable, params: {min_s: 0.3, max_s: 1.5, window_s: 0.2}}
  tilt: {type: orient, arm: peg_arm, params: {approach: "+y", tilt_deg: 2.0}}
  # the search slides with the default (stiff) gains and goes on 2.5 mm after the drop, into the
  # hole; the insertion resists tilting (150 Nm/rad; at the default 40 failed cycles ended with the
  # peg 3-5 degrees off the hole's axis, wedged); each centering step first backs off until the
  # force is under 2 N, as the hole arm springs back after the peg (after a 1 mm lift it pushed the
  # peg 5 mm further back, still in contact, and the steps moved the part with the peg: the offset
  # stayed), then steps with stiff gains. Measured runs: docs/cells.md.
  lateral: {type: lateral_search, arm: peg_arm, params: {approach: "+y", speed_mps: 0.004, max_distance_m: 0.007, press_n: 6.0, f_lateral: 12.0, drop_m: 0.001, after_drop_m: 0.0025}}
  align: {type: orient, arm: peg_arm, params: {approach: "+y", tilt_deg: 0.0}}
  # judged in the hole part's frame (relative_to): the peg TCP 65.5 mm before the hole arm's TCP
  # along +y is the peg 19.5 mm in (home: 115 mm, tip 30 mm out); travel spent pushing the
  # compliant hole arm back is no insertion (it was: a cycle ended "centered" with the peg 17 mm in)
  insert: {type: insert, arm: peg_arm, params: {approach: "+y", goal_along_m: -0.0655, tolerance_m: 0.0005, speed_mps: 0.008, f_max: 25.0, stiffness: [400, 2000, 400, 150, 150, 150], relative_to: hole_arm}}
  center_step: {type: center, arm: peg_arm, params: {approach: "+y", step_m: 0.0005, lift_m: 0.0003, unload_n: 2.0, speed_mps: 0.01, stiffness: [2000, 2000, 2000, 150, 150, 150]}}
  # seed 001's exception-learning loop where S8 gives up (nets/pih_insert_learn.yaml, run by
  # `cell run --learning`): the loop's skills in the peg arm's frame (insertion along +y)
  recall: {type: recall_strategy, arm: peg_arm, params: {f_max: 40.0}}
  demonstrate: {type: demonstration, arm: peg_arm, params: {up: [0.0, -1.0, 0.0]}}   # up: away from the hole
  count: {type: strategy_outcome}
  lift: {type: retract, arm: peg_arm, params: {approach: "+y", distance_m: 0.015}}
  back: {type: move_to, arm: peg_arm, params: {speed_mps: 0.02}}
  press: {type: move_max, arm: peg_arm, params: {approach: "+y", speed_mps: 0.01, f_max: 8.0, hold_n: 10.0, max_distance_m: 0.03, timeout_s: 10}}
classifiers:
  orientation: {type: threshold, model: ../models/pih_dual_arm/threshold_orientation}
  centering: {type: threshold, model: ../models/pih_dual_arm/threshold_centering}
  # seed 002's networks, trained on the same data (the centering one on the Mx/My moments only:
  # S8 presses harder than the campaign's contacts); bind them per transition with `bindings:`
  # (e.g. t1_classified: orientation_dnn) or swap them in while the cell runs
  orientation_dnn: {type: dnn, model: ../models/pih_dual_arm/dnn_orientation}
  centering_dnn: {type: centering_dnn, model: ../models/pih_dual_arm/dnn_centering}
# the DNNs guard the orientation decision and S8 (seed 002): runs of seed 0 with these skills,
# DNNs 74/80 in 11.35 steps (4 x 20 cycles) vs threshold 18/20 in 12.45 (docs/cells.md)
bindings: {t1_classified: orientation_dnn, r_classified: centering_dnn}
nets:
  main: nets/pih_insert.yaml
  learning: nets/pih_insert_learn.yaml   # cell run --learning: the same sequence, seed 001's loop where S8 gives up
paths:                            # the trained models live beside cells/ (docs/cells.md, paths)
  roots: [../models]
learning:                         # seed 001's exception strategies (docs/learning.md)
  store: strategies/pih_dual_arm.sqlite   # beside the cell file; made on first use, kept across runs
  task: insert
  h: 0.8                          # LWR kernel radius in context units (N; torques x10)
  demonstrator: sim               # the simulated operator knows where the hole is
safety:
  force_limit_n: 120.0
  torque_limit_nm: 12.0
  stale_sensor_s: 2.0             # wall time; a loaded machine can stall the lock-stepped sim
run:
  cycles: 20
  seed: 0
  cycle_timeout_s: 60.0
  errors: {pattern: ring, radius_m: 0.004, directions: 8, jitter_m: 0.0005}
