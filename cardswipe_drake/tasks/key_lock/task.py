"""KeyLockTask: the key-and-lock task on the Task interface (issue 13 stage 2), from the stage-1 pieces.

  object and grasp: models.add_key (the key welded in the hand's card_grip frame, the card's Velcro reasoning)
  target: models.add_lock for every lock on the board (the trial's lock carries the board); T = the lock frame K
  success oracle: oracle.LockOracle (the pins: the plug's PD set point; the verdict: turned >= 80 deg, key in,
      not jammed); the other locks' pins hold them locked whatever key comes near
  damage: damage.KeyDamageMonitor (blade twisted or bent past brass's limits, a locked plug forced)
  anchors and phases: anchors.py (start -> insert -> turn, four anchors each by IK from the lock's pose; the
      insert and the turn along the key's tool path, straight_tip_path)
  conditions: conditions.py
Its scenario section is `key_lock` (world/key_lock_config.py); a variant (a condition's `direction`) names
the key in the hand and the trial's lock, "key_b@lock_2".

The stage-1 helpers (anchors, calibration) read a station as `station.plant`, `.wam`, `.key`, `.lock`,
`.task` (the KeyLockConfig) and `.scenario`; `view` gives them that from a built Station or a StationParts,
whose `.task` is this Task object.
"""

from __future__ import annotations

import dataclasses as dc
from typing import Dict, FrozenSet

import numpy as np
from pydrake.systems.primitives import ConstantVectorSource

from cardswipe_drake.scenario import Scenario, ScenarioError
from cardswipe_drake.sequencing.learner import sample_candidates
from cardswipe_drake.tasks.base import (DAMAGE_PERIOD, Anchors, DamageHandles, OracleHandles, StationParts, Task,
                                        TaskModels)
from cardswipe_drake.tasks.key_lock.anchors import (PHASES, STRAIGHT_PHASES, compute_key_anchors, start_configuration,
                                                   straight_tip_path, view)
from cardswipe_drake.tasks.key_lock.conditions import KEY_LOCK_CONDITIONS, parse_variant
from cardswipe_drake.tasks.key_lock.damage import KeyDamageMonitor
from cardswipe_drake.tasks.key_lock.config import TASK_NAME, key_lock_section, mid_air, with_held_key
from cardswipe_drake.tasks.key_lock.models import (KeyModel, LockModel, add_key, add_lock, exclude_collisions,
                                                 make_key_control_plant)
from cardswipe_drake.tasks.key_lock.oracle import LockOracle
from cardswipe_drake.world.key_lock_config import KeyLockConfig, KeyLockConfigError
from cardswipe_drake.world.robot import CARD_GRIP_FRAME


@dc.dataclass(frozen=True)
class KeyLockModels(TaskModels):
    """The key (object), the trial's lock and the other locks on the board (targets; T = the trial's lock's K).
    `systems` holds the lock's oracle once added (its status feeds the damage monitor)."""

    key: KeyModel = None
    lock: LockModel = None
    other_locks: tuple = ()
    config: KeyLockConfig = None
    systems: dict = dc.field(default_factory=dict)


class KeyLockTask(Task):
    name = TASK_NAME
    phases = PHASES

    # --- World ----------------------------------------------------------------------------------
    def add_models(self, plant, parser, scenario: Scenario) -> KeyLockModels:
        config = key_lock_section(scenario)
        key = add_key(plant, config.blank, config.key(), plant.GetFrameByName(CARD_GRIP_FRAME))
        target = config.placement()
        lock = add_lock(plant, config, target, with_board=True)
        others = tuple(add_lock(plant, config, p) for p in config.locks if p.name != target.name)
        return KeyLockModels(object=key.instance, targets=(lock.instance,) + tuple(o.instance for o in others),
                             X_WT=lock.X_WK, key=key, lock=lock, other_locks=others, config=config)

    def exclude_collisions(self, plant, scene_graph, models: KeyLockModels) -> None:
        # The housing, plug and board of one lock touch by construction (the plug sits in its bore).
        exclude_collisions(plant, scene_graph, [(m.instance,) for m in (models.lock,) + models.other_locks])

    def make_control_plant(self, scenario: Scenario, joint_damping=None):
        return make_key_control_plant(key_lock_section(scenario), joint_damping=joint_damping)

    def mid_air(self, scenario: Scenario) -> Scenario:
        """The calibration world: the locks' collision geometry removed (the card's reader.present=false)."""
        return mid_air(scenario)

    def scenario_for_variant(self, scenario: Scenario, variant: str) -> Scenario:
        """The world with the variant's key in the hand and its lock the trial's ("" or "default": as set)."""
        if variant in ("", "default"):
            return scenario
        key, lock = parse_variant(variant)
        try:
            return with_held_key(scenario, key, lock)
        except KeyLockConfigError as e:
            raise ScenarioError(f"key-lock variant {variant!r}: {e}") from None

    # --- Method ---------------------------------------------------------------------------------
    def anchors(self, station, variant: str) -> Anchors:
        found = compute_key_anchors(view(station))
        return Anchors(variant=variant, phases=found.phases,
                       points_T={phase: rows[:, :3] for phase, rows in found.targets.items()})

    def straight_phases(self) -> FrozenSet[str]:
        return STRAIGHT_PHASES

    def straight_path(self, station, q_from, q_to, duration: float):
        return straight_tip_path(view(station), q_from, q_to, duration)

    def start_configuration(self, station, phases, variant: str, anchors: Anchors) -> np.ndarray:
        """The tip 15 cm out from the lock's face on the keyway's axis, the key not turned."""
        return start_configuration(view(station), anchors)

    def move_durations(self, scenario: Scenario):
        return key_lock_section(scenario).key_moves

    def calibration_moves(self, station, rng: np.random.Generator, count: int):
        """From the start configuration: a start, an insert and a turn destination drawn from their anchors, and
        the returns that undo them along the same paths (turn back, withdraw, back to the start), as the
        sequencer makes them after a failure."""
        anchors = self.anchors(station, "")
        home = self.start_configuration(station, self.phases, "", anchors)
        d = self.move_durations(station.scenario)
        straight = {phase: phase in STRAIGHT_PHASES for phase in PHASES}
        moves = [(home, d.back, False)]
        while len(moves) < count:
            start, insert, turn = (sample_candidates(anchors.phases[p], n=1, rng=rng)[0] for p in PHASES)
            moves += [(start, d.start, straight["start"]), (insert, d.insert, straight["insert"]),
                      (turn, d.turn, straight["turn"]), (insert, d.back, straight["turn"]),
                      (start, d.back, straight["insert"]), (home, d.back, straight["start"])]
        return moves[:count]

    # --- Feedback -------------------------------------------------------------------------------
    def _lock_oracle(self, builder, station: StationParts) -> LockOracle:
        """The trial's lock's oracle (its pins and its verdict), added once; the other locks held locked. The
        pins are the plug's only hold, so the damage monitor adds it too when the station has no oracle."""
        models: KeyLockModels = station.models
        if "lock_oracle" in models.systems:
            return models.systems["lock_oracle"]
        plant, config, lock, key = station.plant, models.config, models.lock, models.key
        blade = plant.GetBodyByName(key.blade_body, key.instance)
        plug = plant.GetBodyByName(lock.plug_body, lock.instance)
        oracle = builder.AddNamedSystem("lock_oracle", LockOracle(config, blade.index(), plug.index(),
                                                                  key.X_BladeKey, plant_step=station.scenario.time_step,
                                                                  period=DAMAGE_PERIOD))
        builder.Connect(plant.get_body_poses_output_port(), oracle.GetInputPort("body_poses"))
        builder.Connect(plant.get_state_output_port(lock.instance), oracle.GetInputPort("lock_state"))
        builder.Connect(oracle.GetOutputPort("plug_desired_state"), plant.get_desired_state_input_port(lock.instance))
        idle = builder.AddNamedSystem("plug_no_actuation", ConstantVectorSource(np.zeros(1)))
        builder.Connect(idle.get_output_port(), plant.get_actuation_input_port(lock.instance))
        for other in models.other_locks:
            held = builder.AddNamedSystem(f"{other.name}_pins_locked", ConstantVectorSource(np.zeros(2)))
            builder.Connect(held.get_output_port(), plant.get_desired_state_input_port(other.instance))
            idle = builder.AddNamedSystem(f"{other.name}_no_actuation", ConstantVectorSource(np.zeros(1)))
            builder.Connect(idle.get_output_port(), plant.get_actuation_input_port(other.instance))
        models.systems["lock_oracle"] = oracle
        return oracle

    def add_oracle(self, builder, station: StationParts) -> OracleHandles:
        oracle = self._lock_oracle(builder, station)
        return OracleHandles(system=oracle, success=oracle.GetOutputPort("success"),
                             reason=oracle.GetOutputPort("reason"))

    def add_damage_monitor(self, builder, station: StationParts) -> DamageHandles:
        plant, models = station.plant, station.models
        oracle = self._lock_oracle(builder, station)
        weld = plant.GetJointByName(models.key.blade_weld, models.key.instance)
        damage = builder.AddNamedSystem("key_damage_monitor", KeyDamageMonitor(models.config, int(weld.index()),
                                                                               DAMAGE_PERIOD))
        builder.Connect(plant.get_reaction_forces_output_port(), damage.GetInputPort("reaction_forces"))
        builder.Connect(plant.get_state_output_port(models.lock.instance), damage.GetInputPort("lock_state"))
        builder.Connect(oracle.GetOutputPort("status"), damage.GetInputPort("lock_status"))
        return DamageHandles(system=damage, damaged=damage.GetOutputPort("damaged"),
                             damage_reason=damage.GetOutputPort("damage_reason"))

    def logged_ports(self, station: StationParts, oracle, damage: DamageHandles) -> Dict:
        """The trial's lock's state (2: plug angle rad, rate rad/s), the oracle's status (oracle.STATUS_SIZE) and
        the key damage monitor's detail (6): what scripted.run_insert_turn and the studies read back."""
        lock_oracle = station.models.systems["lock_oracle"]  # added with the damage monitor, which reads its status
        return {"lock_state": station.plant.get_state_output_port(station.models.lock.instance),
                "lock_status": lock_oracle.GetOutputPort("status"),
                "key_damage": damage.system.GetOutputPort("damage")}

    # --- Experiments ----------------------------------------------------------------------------
    def conditions(self) -> Dict[str, Dict]:
        grouped: Dict[str, Dict] = {}
        for condition in KEY_LOCK_CONDITIONS.values():
            grouped.setdefault(condition.experiment, {})[condition.name] = condition
        return grouped
