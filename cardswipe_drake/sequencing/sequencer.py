"""The k-NN behaviour sequencer (paper §V, Fig. 6) as a Drake LeafSystem.

KnnSequencer executes a planner.SequencePlanner inside the diagram: it commands each move to the
JointMoveSource, watches the move finish (or the detector stop it, or the task's damage monitor flag the
object), reads the task's success oracle, and reports the outcome to the planner, which updates the phase's
k-NN model and picks the next destination. It knows the task only through its ports (tasks.base) and the
straight phases and path it is built with. One sequence run end to end is runs/sequence.py.
"""

from typing import Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from cardswipe_drake.world.move_command import MOVE_COMMAND_SIZE, PathCommand
from cardswipe_drake.world.poses import IkError
from cardswipe_drake.sequencing.planner import MoveOutcome, SequencePlanner
from cardswipe_drake.sequencing.return_timing import retraced_fraction, return_duration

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
      successes (1): the task oracle's count of successes (or its latched success); a rise during a move is a
        success of that move (for the card: a read).
      damaged (1): the task's damage monitor; > 0.5 means the experimenter interrupts.
      constrained (1, optional): the detector's latch; unconnected means the detector is off.
    Output ports:
      move_command (10): [move_id, duration s, stoppable (0/1), destination q (7)] for JointMoveSource; phase
        moves are stoppable by the detector, returns are not. A phase move takes its phase's duration, a return
        `back` scaled by the square root of the part of its move's path it retraces (return_timing).
      path_command (abstract motion.PathCommand): for a move of `straight_phases` (and its return),
        `straight_path` to the destination (the card: the straight line of its edge for inserts and slides);
        other moves are minimum-jerk in joint space.
      sequence_state (3): [done (0/1), success (0/1), moves commanded].
    State: the command (discrete), bookkeeping [reads at move start, move end time, waiting], and a
    PlannerHandle (abstract). Updated every 20 ms (an unrestricted update).
    """

    def __init__(self, durations, straight_phases=frozenset(), straight_path=None, n_joints: int = 7,
                 period: float = SEQUENCER_PERIOD):
        """durations: seconds per phase and "back" (scenario sequencer.move_duration). straight_path(q_from,
        q_to, duration) -> PiecewisePolynomial in time from the move's start: how the moves of
        `straight_phases`, and the returns that undo them, move (the task's Task.straight_path). Without one,
        every move is a joint-space move."""
        super().__init__()
        self._durations = durations
        self._straight_phases = frozenset(straight_phases)
        self._straight_path = straight_path
        self._n = n_joints
        self._status = self.DeclareVectorInputPort("move_status", 4)
        self._state_in = self.DeclareVectorInputPort("wam_state", 2 * n_joints)
        self._successes = self.DeclareVectorInputPort("successes", 1)
        self._damaged = self.DeclareVectorInputPort("damaged", 1)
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
        damaged = self._damaged.Eval(context)[0] > 0.5
        if in_flight and not damaged:
            if not (done > 0.5 or stopped > 0.5):
                return
            if np.isnan(book[1]):
                book[1] = t  # the move just ended: let the arm settle before judging and moving on
            if t - book[1] < (STOP_SETTLE if stopped > 0.5 else SETTLE):
                state.get_mutable_discrete_state(self._book).set_value(book)
                return
        reads = self._successes.Eval(context)[0]
        if in_flight or damaged:
            constrained = bool(stopped > 0.5) or (self._constrained.HasValue(context)
                                                  and self._constrained.Eval(context)[0] > 0.5)
            planner.report(MoveOutcome(constrained=constrained, read=reads > book[0], damaged=damaged,
                                       final_q=self._state_in.Eval(context)[:self._n].copy()))
        q_from = self._state_in.Eval(context)[:self._n].copy()
        move_id = command[0] + 1.0
        handle = context.get_abstract_state(self._handle).get_value()
        while True:
            if planner.done:
                book[3], book[4] = 1.0, float(planner.result.success)
                state.get_mutable_discrete_state(self._book).set_value(book)
                return
            move = planner.next_move()
            if move.is_return:  # it undoes the move origin -> destination from where the arm is
                duration = return_duration(self._durations.back,
                                           retraced_fraction(q_from, move.destination, move.origin))
            else:
                duration = getattr(self._durations, move.phase)
            if self._straight_path is None or move.phase not in self._straight_phases:
                break
            try:
                handle.path = PathCommand(move_id, self._straight_path(q_from, move.destination, duration))
                break
            except IkError:
                # No tool path on the arm's IK branch from where it stands (the waypoint bound). A phase attempt is
                # not sent and fails as a constrained one; a return goes back along the joints instead (a
                # minimum-jerk joint move to where its phase move started: no path command for this move id).
                if move.is_return:
                    break
                planner.report(MoveOutcome(unplannable=True, final_q=q_from))
        state.get_mutable_discrete_state(self._command).set_value(
            np.concatenate([[move_id, duration, 0.0 if move.is_return else 1.0], move.destination]))
        book[0], book[1], book[2] = reads, np.nan, book[2] + 1
        state.get_mutable_discrete_state(self._book).set_value(book)
