"""The key-and-lock task (issue 13; the paper's future work, §VII): a brass key held in the BarrettHand's grasp,
inserted into a pin-tumbler lock's keyway and turned. Stage 1: the world, its physics and its oracles; stage 2:
the task on the Task interface (task.py, registered in tasks/__init__.py), its conditions and its report. One job
per module (the station is station.build.build_station's, as for every task):

  task        KeyLockTask: the Task interface's hooks, from the modules below
  conditions  the experiments' conditions (learning, no learning, detector off; 2 locks x 3 keys)
  report      rates with Wilson intervals, learning curves, the learned key-to-lock table
  config    the flat files' loader and the task's scenario changes (the key in the hand, mid-air); the dataclass
            tree is world/key_lock_config.py (the scenario's key_lock section)
  models    the key and the lock (housing, plug on its revolute joint, keyway profile) in a MultibodyPlant, and
            the controller's model of the arm holding the key
  oracle    LockOracle: the pins (the plug's PD set point) and the verdict (success, reason)
  damage    KeyDamageMonitor: a bent or twisted key, a forced locked plug
  anchors   key poses, IK, the four anchors per phase from the lock's pose, tool paths
  scripted  scripted insert-and-turn attempts (the tests' and benchmarks' moves)
"""
