# The key-lock task's scenario (issue 13), what `cardswipe experiment --task key-lock` runs when no --scenario is
# given: layered over default_scenario.yaml. The key_lock section's other values are world/key_lock_config.py's
# defaults (scenarios/key-lock.yaml writes them out). Two choices of stage 2, each by a rule (docs/key_lock.md):
task: key-lock
detector:
  # The geometric mean of the deltas that pass every well-aimed right-key insert and turn (aims up to half the
  # keyway's 0.2 mm clearance off its axis) and stop, before the key damage monitor flags anything, every insert
  # at the face, key turned over, wrong-key turn and half-inserted turn, with the detector in the station:
  # 0.1..0.632 (`python studies/key_lock/key_lock_delta.py --closed-loop`, 5000 calibration samples), so the margin
  # against a false stop is the same factor (2.5x) as against a bad move stopped too late. Re-applied when the key's
  # world got the motors' friction (robot.joint_damping, in the plant and the expected torque: one station builder,
  # issue 22); without it the rule gave 0.126..0.632 and 0.282. The open-loop test (whether the residual ever
  # leaves the cells) gave 0.013..0.632 and 0.091 then, which stops a wrong-key turn only after it has twisted the
  # blade past 2.5 N m: the 100-trial runs at 0.091 damaged wrong keys (docs/key_lock.md).
  delta: 0.251
key_lock:
  key_anchors:
    # One uncertainty of the lock's position for the start and the insert: +-1 mm, half the blade's thickness (the
    # largest aim error at which the blade's tip still overlaps the keyway's mouth). Stage 1's start +-5 mm put
    # a second, five times larger uncertainty on the start, which the straight insert carries to the mouth
    # (22% of it at 10 cm out): every insert then met the face (0/10 opened without learning, 0/20 in stage 1).
    start_half_width: 0.001
    insert_half_width: 0.001
