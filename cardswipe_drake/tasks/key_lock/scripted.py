"""Scripted insert-and-turn moves on the key-lock station (station.build.build_station with a key-lock scenario):
what the physics tests, the benchmark and a person checking the world run. A scripted stand-in for the learner,
not for the physics: the plant, contact, controller and oracle are the real ones.
"""

from __future__ import annotations

import dataclasses as dc
import time
from typing import Optional

import numpy as np

from cardswipe_drake.world.robot import WAM_HOME
from cardswipe_drake.station.simulator import make_simulator
from cardswipe_drake.tasks.key_lock.anchors import key_pose_in_world, solve_key_pose, straight_tip_path
from cardswipe_drake.tasks.key_lock.task import view

SETTLE = 0.2  # s at rest before the first move
PRE_INSERT = 0.015  # m: the tip this far out from the face before the insert


@dc.dataclass(frozen=True)
class InsertTurn:
    """One scripted attempt.

    depth: how far the tip is aimed into the keyway (m; full = blade_length).
    turn_deg: the turn commanded after the insert, in the opening direction (0: no turn).
    held_turn_deg: the key's roll about its axis during the insert (180: turned over).
    offset: the tip's aim off the keyway's axis (x_K, y_K) (m), the whole way in.
    With a detector in the station, its firing stops either move (the move source's stop); a stopped insert
    ends the attempt."""

    depth: float
    turn_deg: float = 90.0
    held_turn_deg: float = 0.0
    offset: tuple = (0.0, 0.0)
    insert_duration: float = 0.8
    turn_duration: float = 0.8
    hold: float = 0.3


def run_insert_turn(station, request: InsertTurn, seed: Optional[int] = None, simulators: Optional[list] = None
                    ) -> dict:
    """Simulates the attempt on `station` (a key-lock station.build.Station); returns what the plant, the oracle and
    the damage monitor saw. `simulators`, if given, receives the Simulator (for its context's logs: station.logs)."""
    key_lock = view(station)
    held = np.radians(request.held_turn_deg)
    ox, oy = request.offset
    q_pre = solve_key_pose(key_lock, key_pose_in_world(key_lock, [ox, oy, PRE_INSERT], held), WAM_HOME)
    q_in = solve_key_pose(key_lock, key_pose_in_world(key_lock, [ox, oy, -request.depth], held), q_pre)
    q_turn = None if request.turn_deg == 0 else solve_key_pose(
        key_lock, key_pose_in_world(key_lock, [ox, oy, -request.depth], held + np.radians(request.turn_deg)), q_in)
    simulator = make_simulator(station, q_pre, seed=seed)
    if simulators is not None:
        simulators.append(simulator)
    context = simulator.get_mutable_context()
    source = station.move_source
    source_context = source.GetMyMutableContextFromRoot(context)
    wall = time.perf_counter()
    simulator.AdvanceTo(SETTLE)
    path = straight_tip_path(key_lock, q_pre, q_in, request.insert_duration)
    path.shiftRight(context.get_time())
    source.SetTrajectory(source_context, path)
    simulator.AdvanceTo(context.get_time() + request.insert_duration + request.hold)
    lock_status = station.oracle.system.GetOutputPort("status")
    oracle_context = station.oracle.system.GetMyContextFromRoot(context)
    depth_after_insert = float(lock_status.Eval(oracle_context)[2])
    insert_stopped = _stopped(station, context)
    turn_stopped = False
    if q_turn is not None and not insert_stopped:  # a stopped insert ends the attempt, as rule (1) would
        path = straight_tip_path(key_lock, q_in, q_turn, request.turn_duration)
        path.shiftRight(context.get_time())
        source.SetTrajectory(source_context, path)
        simulator.AdvanceTo(context.get_time() + request.turn_duration + request.hold)
        turn_stopped = _stopped(station, context)
    wall = time.perf_counter() - wall
    status = lock_status.Eval(oracle_context)
    damage = station.diagram.GetOutputPort("task_damage").Eval(context)
    logs = station.logs(context)
    opening = key_lock.task.lock.open_direction
    plug = logs["lock_state"][:, 0] * opening
    plug_joint = station.plant.GetJointByName(key_lock.lock.plug_joint, key_lock.lock.instance)
    return dict(
        depth_after_insert=depth_after_insert, insert_stopped=insert_stopped, turn_stopped=turn_stopped,
        released=bool(status[0] > 0.5),
        success=bool(station.diagram.GetOutputPort("success").Eval(context)[0] > 0.5),
        reason=station.diagram.GetOutputPort("reason").Eval(context),
        plug_angle_deg=float(np.degrees(plug_joint.get_angle(station.plant_context(context))) * opening),
        max_plug_angle_deg=float(np.degrees(plug.max())), key_roll_deg=float(status[6]),
        damaged=bool(damage[0] > 0.5), damage_reason=station.diagram.GetOutputPort("damage_reason").Eval(context),
        max_twist=float(damage[1]), max_bend_thin=float(damage[2]), max_bend_stiff=float(damage[3]),
        max_locked_plug_torque=float(damage[4]), sim_time=float(context.get_time()), wall_time=wall,
        steps=int(round(context.get_time() / station.scenario.time_step)),
        constrained=(bool(station.diagram.GetOutputPort("constrained").Eval(context)[0] > 0.5)
                     if station.detector is not None else None))


def _stopped(station, context) -> bool:
    """Whether the detector stopped the current move (move_status[3])."""
    return bool(station.diagram.GetOutputPort("move_status").Eval(context)[3] > 0.5)
