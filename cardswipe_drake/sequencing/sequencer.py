"""The k-NN behaviour sequencer (paper §V, Fig. 6) as a Drake LeafSystem, and one sequence run end to end.

KnnSequencer executes a planner.SequencePlanner inside the diagram: it commands each move to the
JointMoveSource, watches the move finish (or the detector stop it, or the damage monitor flag the card),
reads the reader's verdict, and reports the outcome to the planner, which updates the phase's k-NN model
and picks the next destination.
"""

import dataclasses as dc
import time
from typing import Dict, Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from cardswipe_drake.station.motion import MOVE_COMMAND_SIZE, PathCommand
from cardswipe_drake.sequencing.planner import MoveOutcome, SequencePlanner

# Phases whose moves (and returns) carry the card's edge along a straight line: a card enters and runs along a
# slot in a line, and a joint-space move from the start point arcs the edge 2-3 mm across the gap at the top
# face (measured on the insert's stops), one from the insert point arcs it 1-3 mm into the slot floor.
STRAIGHT_PHASES = ("insert", "slide")
SEQUENCER_PERIOD = 0.02  # s: decisions happen at move boundaries; the detector's stop is immediate anyway
SETTLE = 0.05  # s at rest after each move before the next decision (as during calibration)
# After an emergency stop the arm brakes onto the held position (kp 2500/s^2: about 0.1 s). The next move is
# always a return, which the detector does not stop, so it need not wait for the braking torques to die out.
STOP_SETTLE = 0.1  # s


class PlannerHandle:
    """The abstract state of a KnnSequencer: a handle to the trial's SequencePlanner.

    Drake copies abstract state when it updates it; a planner carries the robot's k-NN memory (thousands of
    samples, ~2 ms to deep-copy), which is shared across trials by the experiment runner anyway, so copies
    of the handle share the planner instead of duplicating it. Consequence: cloning a Context mid-sequence
    does not fork the planner (we never do)."""

    def __init__(self, planner: Optional[SequencePlanner] = None):
        self.planner = planner
        self.path = PathCommand()  # the path of the current move, if it has one (a Cartesian slide)

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self


class KnnSequencer(LeafSystem):
    """Runs the paper's start -> insert -> slide sequence (or a part of it) in the diagram.

    Input ports:
      move_status (4): from JointMoveSource: [move_id, progress, done, stopped].
      wam_state (14: q rad, v rad/s): the arm's measured state (recorded as each move's final q).
      reader_status (abstract reader.ReaderStatus): the reader's attempts; a new successful attempt is a read.
      damage (7): from DamageMonitor; damage[0] > 0.5 means the experimenter interrupts.
      constrained (1, optional): the detector's latch; unconnected means the detector is off.
    Output ports:
      move_command (10): [move_id, duration s, stoppable (0/1), destination q (7)] for JointMoveSource; phase
        moves are stoppable by the detector, returns are not.
      path_command (abstract motion.PathCommand): for an insert or a slide (and their returns), the straight
        line of the card's edge to the destination; start moves are minimum-jerk in joint space.
      sequence_state (3): [done (0/1), success (0/1), moves commanded].
    State: the command (discrete), bookkeeping [reads at move start, move end time, waiting], and a
    PlannerHandle (abstract). Updated every 20 ms (an unrestricted update).
    """

    def __init__(self, durations, n_joints: int = 7, period: float = SEQUENCER_PERIOD):
        super().__init__()
        self._durations = durations
        self._straight_path = None
        self._n = n_joints
        self._status = self.DeclareVectorInputPort("move_status", 4)
        self._state_in = self.DeclareVectorInputPort("wam_state", 2 * n_joints)
        from cardswipe_drake.reader.read_model import ReaderStatus
        self._reader = self.DeclareAbstractInputPort("reader_status", AbstractValue.Make(
            ReaderStatus(read=False, message=None, attempts=(), last_reason=None, in_pass=False, speed=0.0)))
        self._damage = self.DeclareVectorInputPort("damage", 7)
        self._constrained = self.DeclareVectorInputPort("constrained", 1)
        self._command = self.DeclareDiscreteState(np.zeros(n_joints + MOVE_COMMAND_SIZE))
        # [reads before the current move, time the current move ended (NaN: still moving), moves commanded, done, success]
        self._book = self.DeclareDiscreteState(np.array([0.0, np.nan, 0.0, 0.0, 0.0]))
        self._handle = self.DeclareAbstractState(AbstractValue.Make(PlannerHandle()))
        self.DeclareStateOutputPort("move_command", self._command)
        self.DeclareAbstractOutputPort("path_command", lambda: AbstractValue.Make(PathCommand()), self._CalcPath,
                                       prerequisites_of_calc={self.abstract_state_ticket(self._handle)})
        self.DeclareVectorOutputPort("sequence_state", 3, self._CalcSequenceState,
                                     prerequisites_of_calc={self.discrete_state_ticket(self._book)})
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._UpdateSequence)

    def SetPlanner(self, context, planner: SequencePlanner, q_now) -> None:
        """Starts a new sequence (context: this system's). q_now: where the arm is, to hold until the first move."""
        context.get_mutable_abstract_state(self._handle).set_value(PlannerHandle(planner))
        command = np.concatenate([[0.0, 1.0, 1.0], np.asarray(q_now, dtype=float)])
        context.get_mutable_discrete_state(self._command).set_value(command)
        context.get_mutable_discrete_state(self._book).set_value(np.array([0.0, 0.0, 0.0, 0.0, 0.0]))

    def SetStraightPath(self, straight_path) -> None:
        """straight_path(q_from, q_to, duration) -> PiecewisePolynomial in time from the move's start: how the
        moves of STRAIGHT_PHASES, and the returns that undo them, move (station.build_station sets
        poses.straight_edge_path). Without one, every move is a joint-space move."""
        self._straight_path = straight_path

    def _CalcPath(self, context, output):
        output.set_value(context.get_abstract_state(self._handle).get_value().path)

    def GetPlanner(self, context) -> SequencePlanner:
        return context.get_abstract_state(self._handle).get_value().planner

    def _CalcSequenceState(self, context, output):
        book = context.get_discrete_state(self._book).get_value()
        output.SetFromVector([book[3], book[4], book[2]])

    def _UpdateSequence(self, context, state):
        planner = context.get_abstract_state(self._handle).get_value().planner
        book = context.get_discrete_state(self._book).get_value().copy()
        if planner is None or book[3] > 0.5:
            return
        t = context.get_time()
        command = context.get_discrete_state(self._command).get_value()
        move_id, progress, done, stopped = self._status.Eval(context)
        if book[2] > 0 and move_id != command[0]:
            return  # the move source has not picked up the commanded move yet
        in_flight = book[2] > 0
        damaged = self._damage.Eval(context)[0] > 0.5
        if in_flight and not damaged:
            if not (done > 0.5 or stopped > 0.5):
                return
            if np.isnan(book[1]):
                book[1] = t  # the move just ended: let the arm settle before judging and moving on
            if t - book[1] < (STOP_SETTLE if stopped > 0.5 else SETTLE):
                state.get_mutable_discrete_state(self._book).set_value(book)
                return
        reads = sum(1 for a in self._reader.Eval(context).attempts if a.read)
        if in_flight or damaged:
            constrained = bool(stopped > 0.5) or (self._constrained.HasValue(context)
                                                  and self._constrained.Eval(context)[0] > 0.5)
            planner.report(MoveOutcome(constrained=constrained, read=reads > book[0], damaged=damaged,
                                       final_q=self._state_in.Eval(context)[:self._n].copy()))
        if planner.done:
            book[3], book[4] = 1.0, float(planner.result.success)
            state.get_mutable_discrete_state(self._book).set_value(book)
            return
        move = planner.next_move()
        duration = getattr(self._durations, "back" if move.is_return else move.phase)
        move_id = command[0] + 1.0
        handle = context.get_abstract_state(self._handle).get_value()
        if self._straight_path is not None and move.phase in STRAIGHT_PHASES:
            q_from = self._state_in.Eval(context)[:self._n].copy()
            handle.path = PathCommand(move_id, self._straight_path(q_from, move.destination, duration))
        state.get_mutable_discrete_state(self._command).set_value(
            np.concatenate([[move_id, duration, 0.0 if move.is_return else 1.0], move.destination]))
        book[0], book[1], book[2] = reads, np.nan, book[2] + 1
        state.get_mutable_discrete_state(self._book).set_value(book)


EXP2_START_HEIGHT = 0.20  # m: Exp. 2 starts with the card 20 cm out from the slot, in front of it


def start_configuration(station, phases, direction: str, anchors) -> np.ndarray:
    """Where a sequence starts. Exp. 1 (slide only): the card inserted in the top of the gap (the entry end
    for `direction`), as the paper's experimenter left it. Exp. 2: the card 20 cm in front of the slot."""
    from cardswipe_drake.world.poses import card_pose_in_world, solve_card_pose
    from cardswipe_drake.runs.simulation import SwipeRequest, slot_path
    seed = anchors.phases[phases[0]][0]
    if phases[0] == "slide":
        p_R, _ = slot_path(station.scenario, SwipeRequest(direction=direction))
    else:
        p_R = np.array([0.0, 0.0, EXP2_START_HEIGHT])
    return solve_card_pose(station, card_pose_in_world(station, p_R), seed)


def run_sequence(station, planner: SequencePlanner, q_start, time_limit: Optional[float] = None,
                 record_html: Optional[str] = None, seed: Optional[int] = None, realtime_rate: float = 0.0) -> Dict:
    """Simulates one behavioural sequence on a station built with_sequencer=True, from rest at q_start,
    until the planner is done (or `time_limit` simulated seconds, a backstop behind the planner's bound).
    Returns the planner's result and what the physics saw (with the station's 500 Hz logs).
    `realtime_rate`: see simulation.make_simulator (1.0 to watch it live in Meshcat)."""
    from cardswipe_drake.runs.simulation import make_simulator
    sequencer = station.systems["sequencer"]
    inspector = station.systems.get("inspector")
    if inspector is not None:
        inspector.SetPlanner(planner)  # names the moves as they start (display only)
    simulator = make_simulator(station, q_start, seed=seed, realtime_rate=realtime_rate)
    context = simulator.get_mutable_context()
    sequencer.SetPlanner(sequencer.GetMyMutableContextFromRoot(context), planner, q_start)
    q = station.scenario.sequencer
    longest = max(dc.astuple(q.move_duration))
    time_limit = time_limit or 3 * q.max_moves * (longest + SETTLE + 2 * SEQUENCER_PERIOD)
    from cardswipe_drake.station.visualization import meshcat_recording
    state_port = sequencer.GetOutputPort("sequence_state")
    sequencer_context = sequencer.GetMyContextFromRoot(context)
    timed_out = False
    decorate = inspector.decorate_replay if inspector is not None else None
    with meshcat_recording(station.meshcat, record_html, frames_per_second=30.0, decorate=decorate):
        wall = time.perf_counter()
        while state_port.Eval(sequencer_context)[0] < 0.5:
            if context.get_time() >= time_limit:
                timed_out = True
                break
            simulator.AdvanceTo(context.get_time() + 0.1)
            if not np.all(np.isfinite(station.plant.GetPositionsAndVelocities(station.plant_context(context)))):
                raise RuntimeError(f"the simulation diverged at t = {context.get_time():.3f} s")
        wall = time.perf_counter() - wall
    oracle = station.systems["reader"]
    oracle_context = oracle.GetMyMutableContextFromRoot(context)
    oracle.Finish(oracle_context)
    status = oracle.GetStatus(oracle_context)
    damage = station.diagram.GetOutputPort("damage").Eval(context)
    reasons = [a.reason or "read" for a in status.attempts]
    return dict(result=planner.result, timed_out=timed_out, sim_time_s=float(context.get_time()),
                logs=station.logs(context),
                wall_time_s=float(wall), max_bend_deg=float(max(damage[1], damage[2])),
                card_left_gap=bool(damage[3]), reader_reasons=reasons,
                reader_reason=None if status.read else (status.last_reason or "missed_slot"))
