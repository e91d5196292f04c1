# The default scenario: the paper's setup (a WAM at 500 Hz, an ISO ID-1 card, a swipe reader on a fixture).
# Every key is optional; anything not given keeps the value of cardswipe_drake/scenario.py's dataclasses.
# Drake's MultibodyPlantConfig (as in Drake's examples/hardware_sim); the keys not given keep Drake's defaults.
plant:
  time_step: 0.002
  discrete_contact_approximation: sap
  contact_model: hydroelastic_with_fallback
  sap_near_rigid_threshold: 1.0
seed: 0
reader:
  present: true
  gap: 0.0012
  depth: 0.018
