# Peg-in-hole, one arm: a Franka Panda holds a square peg above a Cranfield-like plate with a
# square hole; F/T sensors at the wrist and under the plate (the "double F/T sensor" of seed 002).
# Units: metres, kilograms, degrees. World frame (docs/protocol.md): z up, origin at the centre
# of the plate's top surface. TCP: between the fingertips, z out of the gripper, x along the
# finger motion axis; the peg tip is 45 mm beyond the TCP (60 mm peg held 15 mm from its top).
cell: pih_single_arm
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
  tilt: {type: orient, params: {tilt_deg: 0.0}}
  # after_drop_m: go on 2.5 mm once the rim drops away, so the peg slides over the chamfer's foot
  # into the hole (or against its far wall) instead of stopping on the chamfer: stopped there, it
  # jammed on the sim's 0.6 mm wide flat at the chamfer's foot and every cycle went through S8
  lateral: {type: lateral_search, params: {speed_mps: 0.004, max_distance_m: 0.007, press_n: 6.0, f_lateral: 12.0, drop_m: 0.001, after_drop_m: 0.0025}}
  align: {type: orient, params: {tilt_deg: 0.0}}
  insert: {type: insert, params: {goal_along_m: -0.0255, tolerance_m: 0.0005, speed_mps: 0.008, f_max: 25.0}}   # TCP z 25.5 mm: peg 19.5 mm in
  # each centering step unloads by force, lifts 0.3 mm and steps with stiff gains (the peg slides
  # over the chamfer's foot): with every cycle sent through S8 (after_drop_m 0), S8 recovered
  # 55/60 cycles this way vs 30/40 with a 1 mm lift and compliant steps (docs/cells.md)
  center_step: {type: center, params: {step_m: 0.0005, lift_m: 0.0003, unload_n: 2.0, speed_mps: 0.01, stiffness: [2000, 2000, 2000, 150, 150, 150]}}
  # seed 001's exception-learning loop (nets/exception_learning.yaml, run by `cell run --learning`);
  # the places supply what is missing here (the wrench, the context, the pose, the outcome)
  recall: {type: recall_strategy, params: {f_max: 40.0}}   # it starts where the insert jammed, at up to 25 N
  demonstrate: {type: demonstration}      # by learning.demonstrator: the sim operator, or a person (cell teach)
  count: {type: strategy_outcome}
  lift: {type: retract, params: {distance_m: 0.015}}
  back: {type: move_to, params: {speed_mps: 0.02}}
  press: {type: move_max, params: {speed_mps: 0.01, f_max: 8.0, hold_n: 10.0, max_distance_m: 0.03, timeout_s: 10}}
classifiers:                      # named classifier instances the guards call
  orientation: {type: threshold, model: ../models/pih_single_arm/threshold_orientation}
  centering: {type: threshold, model: ../models/pih_single_arm/threshold_centering}
  # seed 002's networks, trained on the same data (the centering one on the Mx/My moments only:
  # S8 presses harder than the campaign's contacts)
  orientation_dnn: {type: dnn, model: ../models/pih_single_arm/dnn_orientation}
  centering_dnn: {type: centering_dnn, model: ../models/pih_single_arm/dnn_centering}
# the DNNs guard the orientation decision and S8 (seed 002): seed 0, threshold 20/20 in 8.15 steps
# vs DNNs 40/40 in 6.0 (2 x 20); seed 1, DNNs 40/40 in 6.9 (docs/cells.md)
bindings: {t1_classified: orientation_dnn, r_classified: centering_dnn}
nets:
  main: nets/pih_insert.yaml      # its recovery subnet: nets/pih_recovery.yaml
  learning: nets/pih_learn.yaml   # cell run --learning: seed 001's straight insertion + nets/exception_learning.yaml
paths:                            # the trained models live beside cells/ (docs/cells.md, paths)
  roots: [../models]
learning:                         # seed 001's exception strategies (docs/learning.md)
  store: strategies/pih_single_arm.sqlite   # beside the cell file; made on first use, kept across runs
  task: insert
  h: 0.8                          # LWR kernel radius in context units (N; torques x10): docs/learning.md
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
