# The key-and-lock task (issue 13), stage 1: loaded by cardswipe_drake.tasks.key_lock.config.load_key_lock_scenario
# (top-level keys are the package Scenario's or the task's own). Everything the issue asks to live in the scenario:
# the locks' poses, the keyway profile, the keys' bitting, which key fits which lock (a key fits a lock when its
# bitting equals the lock's pinning: here key_a fits lock_1 and key_c fits lock_2), the tolerances. Values are
# the defaults of config.py, written out.
time_step: 0.002
seed: 0
locks:
  - {name: lock_1, face_position: [0.78, 0.0, 0.60], yaw_deg: 0.0, pinning: [3, 5, 2, 6, 4]}
  - {name: lock_2, face_position: [0.78, 0.06, 0.60], yaw_deg: 0.0, pinning: [6, 2, 4, 1, 3]}
target_lock: lock_1
lock:
  present: true
  plug_radius: 0.00635
  plug_length: 0.030
  keyway_clearance: 0.0002
  keyway_depth: 0.0285
  ward_depth: 0.0008
  open_direction: 1
  hold_stiffness: 150.0
  insert_tolerance: 0.0005
  release_angle_deg: 2.0
  success_angle_deg: 80.0
  jam_roll_deg: 10.0
blank:
  blade_length: 0.028
  blade_height: 0.008
  blade_thickness: 0.002
  groove_depth: 0.0008
keys:
  - {name: key_a, bitting: [3, 5, 2, 6, 4]}
  - {name: key_b, bitting: [3, 5, 2, 6, 1]}
  - {name: key_c, bitting: [6, 2, 4, 1, 3]}
held_key: key_a
key_damage:
  max_blade_torsion: 2.5
  max_blade_bending: 0.0
  max_locked_plug_torque: 2.5
key_anchors:
  start_distance: 0.10
  start_half_width: 0.005
  insert_half_width: 0.001
  turn_low_deg: 45.0
  turn_high_deg: 110.0
