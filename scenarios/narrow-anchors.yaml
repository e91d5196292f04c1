# The narrow reading of the paper's insert and slide anchors (sessions 1-2, the 100-trial run of commit d2b25d2):
# the card's edge ends the insert in the gap, 0.3-1.5 mm off the floor, its hand within 1.5 mm of the gap's
# centre line; the slide ends 1 cm beyond the exit end, within 2 mm of the centre line, -1..+5 mm up.
# The default (cardswipe_drake/scenario.py, AnchorsConfig) is the paper's text: regions the size of the end faces.
# Use: cardswipe experiment --exp 1 --scenario scenarios/narrow-anchors.yaml ...
anchors:
  insert_half_width: 0.0015
  insert_z_low: 0.0003
  insert_z_high: 0.0015
  slide_half_width: 0.002
  slide_z_low: -0.001
  slide_z_high: 0.005
