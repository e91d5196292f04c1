"""The key-and-lock task (issue 13; the paper's future work, §VII): a brass key held in the BarrettHand's grasp,
inserted into a pin-tumbler lock's keyway and turned. Stage 1: the world, its physics and its oracles; the Task
registration comes with the Task interface (issue 12 §5). One job per module:

  config    the dataclass tree (lock, keys, damage, anchors, move durations) and its YAML loader
  models    the key and the lock (housing, plug on its revolute joint, keyway profile) in a MultibodyPlant
  oracle    LockOracle: the pins (the plug's PD set point) and the verdict (success, reason)
  damage    KeyDamageMonitor: a bent or twisted key, a forced locked plug
  anchors   key poses, IK, the four anchors per phase from the lock's pose, tool paths
  station   build_key_lock_station: the Diagram, from the package's robot, controller and sensing
  scripted  scripted insert-and-turn attempts (the tests' and benchmarks' moves)
"""
