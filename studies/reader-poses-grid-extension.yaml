# The four poses that extend the first pass (docs/results/poses, points 0-4 of reader-poses.yaml) to the issue 9 §3
# grid of nine; a sweep point keeps its seeds in any points file, so this run plus the first pass equals a run of
# reader-poses.yaml. Run with --scenario scenarios/narrow-anchors.yaml.
- {reader.slot_floor_position: [0.80, 0.0, 0.60], reader.yaw_deg: 15.0}
- {reader.slot_floor_position: [0.80, 0.0, 0.60], reader.yaw_deg: -15.0}
- {reader.slot_floor_position: [0.80, 0.05, 0.65], reader.yaw_deg: -15.0}
- {reader.slot_floor_position: [0.85, -0.05, 0.60], reader.yaw_deg: 15.0}
