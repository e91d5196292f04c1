# Reader poses of the issue 9 §3 grid that the WAM cannot serve: an anchor's IK has no solution (the bottom-up
# start, 10 cm out and up to 12 cm above the slot floor, needs the card lower or nearer than the arm reaches with
# the card upright). tests/test_reader_poses.py checks that each still raises IkError and names it.
- {reader.slot_floor_position: [0.75, 0.0, 0.60], reader.yaw_deg: 0.0}
- {reader.slot_floor_position: [0.80, 0.0, 0.55], reader.yaw_deg: 0.0}
