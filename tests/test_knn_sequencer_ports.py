"""The KnnSequencer LeafSystem alone (sequencing/sequencer.py), its inputs fixed as Drake's bindings tests fix
them: what it commands, when it judges a finished or stopped move, and what it reports. The planner is a
scripted stand-in (sequencing logic only; the real planner in the real diagram is tests/test_sequencer.py)."""

from types import SimpleNamespace

import numpy as np
from pydrake.systems.analysis import Simulator

from cardswipe_drake.sequencing.sequencer import SEQUENCER_PERIOD, SETTLE, STOP_SETTLE, KnnSequencer
from cardswipe_drake.world.poses import IkError

DURATIONS = SimpleNamespace(start=0.5, insert=0.4, slide=0.35, back=0.3)
INSERT = SimpleNamespace(phase="insert", is_return=False, destination=np.full(7, 0.1))
# A return undoes the move origin -> destination (it goes from where the arm is to the undone move's origin).
BACK = SimpleNamespace(phase="insert", is_return=True, origin=np.full(7, 0.1), destination=np.full(7, -0.1))


class ScriptedPlanner:
    """A stand-in for SequencePlanner: hands out `moves` in order, records the outcomes, done after the last."""

    def __init__(self, moves):
        self.moves, self.outcomes = list(moves), []
        self.result = SimpleNamespace(success=False)

    @property
    def done(self):
        return len(self.outcomes) == len(self.moves)

    def next_move(self):
        return self.moves[len(self.outcomes)]

    def report(self, outcome):
        self.outcomes.append(outcome)
        self.result.success = outcome.read


def test_the_sequencer_commands_waits_judges_and_reports():
    assert SETTLE < STOP_SETTLE
    sequencer = KnnSequencer(DURATIONS)
    context = sequencer.CreateDefaultContext()

    def inputs(status, successes=0.0, q=0.0):
        sequencer.GetInputPort("move_status").FixValue(context, np.array(status, dtype=float))
        sequencer.GetInputPort("wam_state").FixValue(context, np.concatenate([np.full(7, q), np.zeros(7)]))
        sequencer.GetInputPort("successes").FixValue(context, [successes])
        sequencer.GetInputPort("damaged").FixValue(context, [0.0])

    planner = ScriptedPlanner([INSERT, BACK])
    inputs([0, 0, 0, 0])
    sequencer.SetPlanner(context, planner, np.zeros(7))
    simulator = Simulator(sequencer, context)
    command = lambda: sequencer.GetOutputPort("move_command").Eval(context)  # noqa: E731
    state = lambda: sequencer.GetOutputPort("sequence_state").Eval(context)  # noqa: E731

    simulator.AdvanceTo(0.001)  # the first decision, at t = 0
    assert np.array_equal(command(), np.concatenate([[1, DURATIONS.insert, 1], INSERT.destination]))

    inputs([1, 1, 1, 0], successes=1.0, q=0.2)  # the insert finished, and the oracle counted a success
    simulator.AdvanceTo(SEQUENCER_PERIOD + 0.001)  # it ended here: the arm settles first
    assert planner.outcomes == []
    simulator.AdvanceTo(SEQUENCER_PERIOD + SETTLE + SEQUENCER_PERIOD + 0.001)
    (insert,) = planner.outcomes
    assert insert.read and not insert.constrained and not insert.damaged and np.allclose(insert.final_q, 0.2)
    # the return: not stoppable by the detector, the back duration
    assert np.array_equal(command(), np.concatenate([[2, DURATIONS.back, 0], BACK.destination]))
    assert np.array_equal(state(), [0, 0, 2])  # not done, two moves commanded (the insert, the return)

    t = context.get_time()
    simulator.AdvanceTo(t + 2 * SEQUENCER_PERIOD)  # the move source still shows move 1: nothing is judged
    assert len(planner.outcomes) == 1

    inputs([2, 0.5, 0, 1], successes=1.0, q=-0.05)  # move 2 stopped half way
    t = context.get_time()
    simulator.AdvanceTo(t + SETTLE + 2 * SEQUENCER_PERIOD)  # longer than a finished move waits, shorter than a stop
    assert len(planner.outcomes) == 1
    simulator.AdvanceTo(t + STOP_SETTLE + 2 * SEQUENCER_PERIOD)
    back = planner.outcomes[1]
    assert back.constrained and not back.read  # no new success during it
    assert np.array_equal(state(), [1, 0, 2])  # done, the last move did not succeed, still two moves


def test_a_phase_move_with_no_tool_path_is_reported_unplannable_and_the_next_is_commanded():
    # The straight path of the first insert has no IK solution (the waypoint bound): it is never commanded; the
    # planner hears it as unplannable at once and the next move goes out in the same decision. A return whose
    # straight path fails goes back along the joints: commanded, with no path command for its move id.
    SECOND = SimpleNamespace(phase="insert", is_return=False, destination=np.full(7, 0.3))
    calls = []

    def straight_path(q_from, q_to, duration):
        calls.append(float(q_to[0]))
        if len(calls) in (1, 3):  # the first insert, and the return
            raise IkError("no WAM configuration within 0.25 rad of the previous waypoint")
        return "a path"

    sequencer = KnnSequencer(DURATIONS, straight_phases=frozenset({"insert"}), straight_path=straight_path)
    context = sequencer.CreateDefaultContext()
    sequencer.GetInputPort("move_status").FixValue(context, np.zeros(4))
    sequencer.GetInputPort("wam_state").FixValue(context, np.zeros(14))
    sequencer.GetInputPort("successes").FixValue(context, [0.0])
    sequencer.GetInputPort("damaged").FixValue(context, [0.0])
    planner = ScriptedPlanner([INSERT, SECOND, BACK])
    sequencer.SetPlanner(context, planner, np.zeros(7))
    simulator = Simulator(sequencer, context)
    simulator.AdvanceTo(0.001)
    (never_sent,) = planner.outcomes
    assert never_sent.unplannable and not never_sent.constrained and np.allclose(never_sent.final_q, 0.0)
    command = sequencer.GetOutputPort("move_command").Eval(context)
    assert np.array_equal(command, np.concatenate([[1, DURATIONS.insert, 1], SECOND.destination]))
    assert sequencer.GetOutputPort("path_command").Eval(context).move_id == 1

    sequencer.GetInputPort("move_status").FixValue(context, np.array([1, 1, 1, 0], dtype=float))
    simulator.AdvanceTo(SEQUENCER_PERIOD + SETTLE + SEQUENCER_PERIOD + 0.001)
    command = sequencer.GetOutputPort("move_command").Eval(context)
    assert np.array_equal(command[:3], [2, command[1], 0]) and np.array_equal(command[3:], BACK.destination)
    assert sequencer.GetOutputPort("path_command").Eval(context).move_id != 2  # along the joints
