# Reader poses for issue 9 §3 (learning wherever the reader stands), on the narrow anchor reading
# (run with --scenario scenarios/narrow-anchors.yaml). Each entry is one sweep point: a set of scenario overrides.
# The default pose is the fixture 0.8 m out at 0.6 m height; the others move it up to 5 cm along each axis and
# turn it up to 15 degrees. The first five are the first pass's (docs/results/poses); the last four extend it to
# the issue's grid. Two more, 5 cm nearer (x 0.75) and 5 cm lower (z 0.55), are out of the arm's reach for the
# bottom-up start: studies/reader-poses-unreachable.yaml, checked by tests/test_reader_poses.py.
- {reader.slot_floor_position: [0.80, 0.0, 0.60], reader.yaw_deg: 0.0}
- {reader.slot_floor_position: [0.85, 0.0, 0.60], reader.yaw_deg: 0.0}
- {reader.slot_floor_position: [0.80, 0.05, 0.60], reader.yaw_deg: 10.0}
- {reader.slot_floor_position: [0.80, -0.05, 0.60], reader.yaw_deg: -10.0}
- {reader.slot_floor_position: [0.80, 0.0, 0.65], reader.yaw_deg: 15.0}
- {reader.slot_floor_position: [0.80, 0.0, 0.60], reader.yaw_deg: 15.0}
- {reader.slot_floor_position: [0.80, 0.0, 0.60], reader.yaw_deg: -15.0}
- {reader.slot_floor_position: [0.80, 0.05, 0.65], reader.yaw_deg: -15.0}
- {reader.slot_floor_position: [0.85, -0.05, 0.60], reader.yaw_deg: 15.0}
