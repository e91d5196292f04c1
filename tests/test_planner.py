"""Tests for the sequencing rules of paper §V / Fig. 6.

No physics here: a scripted stand-in environment forces the outcomes (the detector fires on
chosen attempts of chosen phases, the reader reads or not). The planner never sees the
difference, which is the point of keeping it free of Drake.
"""

import copy

import numpy as np
import pytest

from cardswipe_drake.sequencing.learner import PhaseModel, make_phase_models
from cardswipe_drake.sequencing.planner import (
    PHASE_MOVE, REASON_BOUND, REASON_DAMAGED, REASON_NOT_READ, REASON_READ, RETURN_MOVE,
    MoveOutcome, PlannerInputError, SequencePlanner)

N_JOINTS = 7
EXP2_PHASES = ["start", "insert", "slide"]


def rectangle(offset):
    """Axis-aligned anchors on joints 0 and 1, so (u, v) of a destination can be read back."""
    base = np.full(N_JOINTS, float(offset))
    corners = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    anchors = np.tile(base, (4, 1))
    anchors[:, :2] += corners
    return anchors


ANCHORS = {"start": rectangle(10.0), "insert": rectangle(20.0), "slide": rectangle(30.0)}
HOME = np.zeros(N_JOINTS)


def uv(q, phase):
    """Where in its phase's rectangle a destination lies, in [0, 1]^2."""
    return np.asarray(q)[:2] - ANCHORS[phase][0, :2]


class ScriptedEnvironment:
    """Stand-in for the physics: outcomes are scripted per (phase, attempt_index).

    constrained: set of (phase, attempt_index) on which the detector fires.
    read: callable(slide_move) -> bool for unconstrained slide moves (default: never reads).
    damaged: set of (phase, attempt_index) that bend the card too far.
    """

    def __init__(self, constrained=(), read=lambda move: False, damaged=()):
        self.constrained = set(constrained)
        self.read = read
        self.damaged = set(damaged)

    def __call__(self, move):
        if move.kind == RETURN_MOVE:
            return MoveOutcome()
        key = (move.phase, move.attempt_index)
        constrained = key in self.constrained
        read = move.phase == "slide" and not constrained and bool(self.read(move))
        return MoveOutcome(constrained=constrained, read=read, damaged=key in self.damaged)


def run(planner, environment):
    moves = []
    while not planner.done:
        move = planner.next_move()
        moves.append(move)
        planner.report(environment(move))
    return moves


def make_planner(phases=EXP2_PHASES, learning=True, seed=0, models=None, **kwargs):
    """A planner whose bound on phase moves (40 unless given) stays clear of the rules these tests script; the
    scenario's own bound (sequencer.max_moves, the planner's default) is tested where it is named."""
    start = HOME if phases == EXP2_PHASES else ANCHORS["insert"][0]
    kwargs.setdefault("max_attempts", 40)
    return SequencePlanner(phases, ANCHORS, start, learning=learning, rng_seed=seed,
                           models=models, **kwargs)


def kinds_and_phases(moves):
    return [(m.kind, m.phase, m.attempt_index) for m in moves]


def always(move):
    return True


def test_clean_sequence_reads_and_labels_every_phase_success():
    planner = make_planner()
    moves = run(planner, ScriptedEnvironment(read=always))
    assert kinds_and_phases(moves) == [
        (PHASE_MOVE, "start", 0), (PHASE_MOVE, "insert", 0), (PHASE_MOVE, "slide", 0)]
    result = planner.result
    assert result.success and result.read and result.reason == REASON_READ
    assert not result.damaged and not result.bound_hit
    assert [r.label for r in result.moves] == [True, True, True]
    for move in moves:
        model = planner.models[move.phase]
        np.testing.assert_array_equal(model.destinations, [move.destination])
        np.testing.assert_array_equal(model.labels, [True])


def test_destinations_lie_in_their_phase_region():
    moves = run(make_planner(seed=3), ScriptedEnvironment(read=always))
    for move in moves:
        u, v = uv(move.destination, move.phase)
        assert -1e-12 <= u <= 1 + 1e-12 and -1e-12 <= v <= 1 + 1e-12
        np.testing.assert_allclose(move.destination[2:], ANCHORS[move.phase][0, 2:], atol=1e-12)


def test_rule1_constrained_phase_fails_and_backtracks_to_its_start():
    planner = make_planner()
    moves = run(planner, ScriptedEnvironment(constrained={("insert", 0)}, read=always))
    assert kinds_and_phases(moves) == [
        (PHASE_MOVE, "start", 0), (PHASE_MOVE, "insert", 0), (RETURN_MOVE, "insert", 0),
        (PHASE_MOVE, "insert", 1), (PHASE_MOVE, "slide", 0)]
    start, bad_insert, back, insert, slide = moves
    np.testing.assert_array_equal(back.origin, bad_insert.destination)
    np.testing.assert_array_equal(back.destination, start.destination)
    np.testing.assert_array_equal(insert.origin, start.destination)
    assert [r.label for r in planner.log] == [True, False, None, True, True]
    insert_model = planner.models["insert"]
    np.testing.assert_array_equal(insert_model.destinations,
                                  [bad_insert.destination, insert.destination])
    np.testing.assert_array_equal(insert_model.labels, [False, True])
    assert planner.result.detector_firings == 1 and planner.result.success


def test_rule2_ten_constrained_slides_fail_the_insert_and_return_to_its_start():
    planner = make_planner()
    constrained = {("slide", k) for k in range(10)}
    moves = run(planner, ScriptedEnvironment(constrained=constrained, read=always))
    steps = kinds_and_phases(moves)
    # start, insert, then ten (slide, return) pairs, then the insert is undone too.
    assert steps[:2] == [(PHASE_MOVE, "start", 0), (PHASE_MOVE, "insert", 0)]
    for k in range(10):
        assert steps[2 + 2 * k: 4 + 2 * k] == [(PHASE_MOVE, "slide", k), (RETURN_MOVE, "slide", k)]
    assert steps[22:] == [(RETURN_MOVE, "insert", 0), (PHASE_MOVE, "insert", 1),
                          (PHASE_MOVE, "slide", 10)]
    start, first_insert = moves[0], moves[1]
    undo_insert, second_insert = moves[22], moves[23]
    np.testing.assert_array_equal(undo_insert.origin, first_insert.destination)
    np.testing.assert_array_equal(undo_insert.destination, start.destination)
    np.testing.assert_array_equal(second_insert.origin, start.destination)
    np.testing.assert_array_equal(planner.models["insert"].labels, [False, True])
    np.testing.assert_array_equal(planner.models["insert"].destinations[0],
                                  first_insert.destination)
    slide_model = planner.models["slide"]
    assert slide_model.n_failures == 10 and slide_model.n_successes == 1
    np.testing.assert_array_equal(planner.models["start"].labels, [True])
    assert planner.result.success and planner.result.detector_firings == 10


def test_rule2_needs_the_failures_in_a_row():
    # Nine constrained inserts, one good insert that the slide then defeats ten times, and a
    # single further constrained insert: never ten inserts in a row, so start never fails.
    constrained = {("insert", k) for k in range(9)} | {("slide", k) for k in range(10)}
    constrained.add(("insert", 10))
    planner = make_planner(max_attempts=100)
    moves = run(planner, ScriptedEnvironment(constrained=constrained, read=always))
    assert planner.result.success
    assert all(not (m.kind == RETURN_MOVE and m.phase == "start") for m in moves)
    np.testing.assert_array_equal(planner.models["start"].labels, [True])
    assert planner.models["insert"].n_failures == 9 + 1 + 1


def test_rule2_counts_the_limit_given():
    planner = make_planner(consecutive_next_failures=3)
    moves = run(planner, ScriptedEnvironment(constrained={("insert", k) for k in range(3)},
                                             read=always))
    assert kinds_and_phases(moves)[:8] == [
        (PHASE_MOVE, "start", 0),
        (PHASE_MOVE, "insert", 0), (RETURN_MOVE, "insert", 0),
        (PHASE_MOVE, "insert", 1), (RETURN_MOVE, "insert", 1),
        (PHASE_MOVE, "insert", 2), (RETURN_MOVE, "insert", 2), (RETURN_MOVE, "start", 0)]
    np.testing.assert_array_equal(moves[7].destination, HOME)
    assert moves[8].kind == PHASE_MOVE and moves[8].phase == "start"
    np.testing.assert_array_equal(moves[8].origin, HOME)


def test_first_phase_is_just_retried_however_often_it_is_constrained():
    planner = make_planner(phases=["slide"], max_attempts=30)
    moves = run(planner, ScriptedEnvironment(constrained={("slide", k) for k in range(12)},
                                             read=always))
    assert planner.result.success and planner.result.n_attempts == 13
    for move in moves:
        expected_origin = ANCHORS["insert"][0] if move.is_phase else move.origin
        np.testing.assert_array_equal(move.origin, expected_origin)


def test_rule3_completed_sequence_without_read_fails_the_whole_chain():
    planner = make_planner()
    moves = run(planner, ScriptedEnvironment(constrained={("insert", 0)}))
    result = planner.result
    assert result.reason == REASON_NOT_READ and not result.success and not result.read
    assert [r.label for r in planner.log] == [False, False, None, False, False]
    for phase in EXP2_PHASES:
        model = planner.models[phase]
        assert model.n_successes == 0
        np.testing.assert_array_equal(
            model.destinations, [m.destination for m in moves if m.is_phase and m.phase == phase])


def test_read_during_a_constrained_last_move_still_counts():
    planner = make_planner(phases=["slide"])

    def environment(move):
        return MoveOutcome(constrained=True, read=True)
    run(planner, environment)
    assert planner.result.success and planner.result.n_moves == 1
    assert planner.log[0].label is True


def test_read_outside_the_last_phase_is_ignored():
    planner = make_planner()

    def environment(move):
        return MoveOutcome(read=move.phase == "insert")
    run(planner, environment)
    assert planner.result.reason == REASON_NOT_READ and not planner.result.read


def test_every_move_starts_where_the_previous_one_was_planned_to_end():
    for seed in range(5):
        script_rng = np.random.default_rng(100 + seed)
        planner = make_planner(seed=seed, max_attempts=60, consecutive_next_failures=4)

        def environment(move):
            if move.is_return:
                return MoveOutcome()
            constrained = bool(script_rng.random() < 0.6)
            read = move.phase == "slide" and not constrained and bool(script_rng.random() < 0.2)
            return MoveOutcome(constrained=constrained, read=read)
        moves = run(planner, environment)
        np.testing.assert_array_equal(moves[0].origin, HOME)
        for previous, move in zip(moves, moves[1:]):
            np.testing.assert_array_equal(move.origin, previous.destination)
        undone = {(m.phase, m.attempt_index): m for m in moves if m.is_phase}
        for move in moves:
            if move.is_return:
                np.testing.assert_array_equal(move.destination,
                                              undone[(move.phase, move.attempt_index)].origin)
        for move in moves:
            if move.is_phase and move.phase != "start":
                previous_phase = EXP2_PHASES[EXP2_PHASES.index(move.phase) - 1]
                assert any(np.array_equal(move.origin, m.destination) for m in moves
                           if m.is_phase and m.phase == previous_phase)


def test_bound_ends_the_sequence():
    planner = make_planner(max_attempts=7)
    moves = run(planner, ScriptedEnvironment(constrained={("start", k) for k in range(100)}))
    result = planner.result
    assert result.bound_hit and result.reason == REASON_BOUND and not result.success
    assert result.n_attempts == 7 and sum(m.is_phase for m in moves) == 7
    with pytest.raises(RuntimeError):
        planner.next_move()


def test_bound_leaves_the_unfinished_chain_unlabelled():
    planner = make_planner(max_attempts=4)
    run(planner, ScriptedEnvironment(constrained={("slide", k) for k in range(100)}))
    assert planner.result.bound_hit
    np.testing.assert_array_equal(planner.models["start"].labels, [])
    np.testing.assert_array_equal(planner.models["slide"].labels, [False, False])


def test_damage_ends_the_sequence_and_fails_the_chain():
    planner = make_planner()
    moves = run(planner, ScriptedEnvironment(damaged={("insert", 0)}, read=always))
    result = planner.result
    assert result.damaged and result.reason == REASON_DAMAGED and not result.success
    assert len(moves) == 2
    assert [r.label for r in planner.log] == [False, False]


def test_models_carry_over_and_learning_focuses_on_the_reading_corner():
    def reads_in_corner(move):
        u, v = uv(move.destination, "slide")
        return u < 0.3 and v < 0.3

    def late_success_rate(learning):
        models = make_phase_models(["slide"], learning)
        outcomes = []
        for trial in range(40):
            planner = make_planner(phases=["slide"], learning=learning, seed=trial, models=models)
            run(planner, ScriptedEnvironment(read=reads_in_corner))
            outcomes.append(planner.result.success)
        assert models["slide"].n_samples == 40
        return np.mean(outcomes[20:])
    # Chance is 9 % of the region; a learner that found the corner keeps choosing it.
    assert late_success_rate(True) >= 0.8
    assert late_success_rate(False) <= 0.35


def test_no_learning_chooses_uniformly_despite_data():
    models = make_phase_models(["slide"], learning=False)
    for u in np.linspace(0, 0.2, 10):
        models["slide"].record(ANCHORS["slide"][0] + np.r_[u, u, np.zeros(5)], True)
    for u in np.linspace(0.5, 1.0, 10):
        models["slide"].record(ANCHORS["slide"][0] + np.r_[u, u, np.zeros(5)], False)
    us = []
    for seed in range(300):
        planner = make_planner(phases=["slide"], learning=False, seed=seed, models=models)
        us.append(uv(planner.next_move().destination, "slide")[0])
    counts = np.histogram(us, bins=4, range=(0, 1))[0]
    # 75 expected per quarter, sd ~7.5: a 4-sd band.
    assert counts.min() > 45 and counts.max() < 105


def test_same_seed_same_sequence_and_different_seed_differs():
    constrained = {("insert", 0), ("slide", 0), ("slide", 1)}

    def destinations(seed):
        moves = run(make_planner(seed=seed), ScriptedEnvironment(constrained=constrained,
                                                                 read=always))
        return np.array([m.destination for m in moves])
    np.testing.assert_array_equal(destinations(5), destinations(5))
    assert not np.array_equal(destinations(5), destinations(6))


def test_next_move_is_idempotent_until_reported():
    planner = make_planner()
    first = planner.next_move()
    assert planner.next_move() is first and planner.pending_move is first
    planner.report(MoveOutcome())
    assert planner.next_move() is not first
    with pytest.raises(ValueError):
        first.destination[0] = 1.0


def test_log_serialises_to_plain_dicts():
    planner = make_planner()
    run(planner, ScriptedEnvironment(constrained={("slide", 0)}, read=always))
    rows = planner.result.moves_as_dicts()
    assert [row["kind"] for row in rows] == ["phase", "phase", "phase", "return", "phase"]
    assert rows[2]["constrained"] and rows[2]["label"] is False and rows[3]["label"] is None
    assert all(isinstance(x, float) for row in rows for x in row["destination"])


@pytest.mark.parametrize("kwargs, field", [
    (dict(phases=[]), "phases"),
    (dict(phases="slide"), "phases"),
    (dict(anchors={"slide": ANCHORS["slide"]}), "anchors"),
    (dict(anchors={**ANCHORS, "insert": np.zeros((4, 6))}), "anchors"),
    (dict(start_q=np.zeros(6)), "anchors"),
    (dict(rng_seed=None), "rng_seed"),
    (dict(max_attempts=0), "max_attempts"),
    (dict(models={"start": PhaseModel(), "insert": PhaseModel()}), "models"),
    (dict(models=make_phase_models(EXP2_PHASES, learning=False)), "learning"),
])
def test_bad_arguments_are_named(kwargs, field):
    arguments = dict(phases=EXP2_PHASES, anchors=ANCHORS, start_q=HOME, learning=True,
                     rng_seed=0)
    arguments.update(kwargs)
    with pytest.raises(PlannerInputError, match=field):
        SequencePlanner(**arguments)


def test_bad_report_is_rejected():
    planner = make_planner()
    with pytest.raises(RuntimeError):
        planner.report(MoveOutcome())
    planner.next_move()
    with pytest.raises(PlannerInputError, match="outcome"):
        planner.report({"constrained": False})
    with pytest.raises(PlannerInputError, match="outcome.read"):
        planner.report(MoveOutcome(read=None))


def test_a_deep_copy_plans_independently_and_identically():
    # Drake clones abstract state with copy.deepcopy, so a copied planner must behave the same.
    planner = make_planner(seed=9)
    planner.next_move()
    planner.report(MoveOutcome())
    twin = copy.deepcopy(planner)
    a, b = planner.next_move(), twin.next_move()
    np.testing.assert_array_equal(a.destination, b.destination)
    planner.report(MoveOutcome(constrained=True))
    assert twin.pending_move is b and len(twin.log) == 1 and len(planner.log) == 2


def test_an_unplannable_attempt_fails_like_a_constrained_one_with_nothing_to_undo():
    # The insert's first attempt had no tool path from where the arm stood: never sent, so no return follows;
    # it is labelled failure, and the next insert starts from the start destination again.
    planner = make_planner()
    moves = []
    while not planner.done:
        move = planner.next_move()
        moves.append(move)
        unplannable = (move.phase, move.attempt_index) == ("insert", 0)
        planner.report(MoveOutcome(unplannable=unplannable, read=move.phase == "slide"))
    assert kinds_and_phases(moves) == [
        (PHASE_MOVE, "start", 0), (PHASE_MOVE, "insert", 0), (PHASE_MOVE, "insert", 1), (PHASE_MOVE, "slide", 0)]
    start, never_sent, insert, _ = moves
    np.testing.assert_array_equal(insert.origin, start.destination)
    assert [r.label for r in planner.log] == [True, False, True, True]
    np.testing.assert_array_equal(planner.models["insert"].labels, [False, True])
    result = planner.result
    assert result.success and result.unplannable_moves == 1 and result.detector_firings == 0


def test_ten_unplannable_slides_in_a_row_fail_the_insert_as_rule_2_says():
    planner = make_planner(max_attempts=40)
    moves = []
    while not planner.done:
        move = planner.next_move()
        moves.append(move)
        unplannable = move.phase == "slide" and move.attempt_index < 10
        planner.report(MoveOutcome(unplannable=unplannable, read=move.phase == "slide" and not unplannable))
    # start, insert, ten slides never sent, then the insert undone (a return) and tried again
    assert kinds_and_phases(moves[:13]) == ([(PHASE_MOVE, "start", 0), (PHASE_MOVE, "insert", 0)]
                                            + [(PHASE_MOVE, "slide", i) for i in range(10)]
                                            + [(RETURN_MOVE, "insert", 0)])
    assert moves[13].kind == PHASE_MOVE and moves[13].phase == "insert"
    assert planner.result.unplannable_moves == 10


def test_a_return_cannot_be_reported_unplannable():
    planner = make_planner()
    for outcome in (MoveOutcome(), MoveOutcome(constrained=True)):  # start, then a constrained insert
        planner.next_move()
        planner.report(outcome)
    assert planner.next_move().kind == RETURN_MOVE
    with pytest.raises(PlannerInputError, match="unplannable"):
        planner.report(MoveOutcome(unplannable=True))
    assert planner.next_move().kind == RETURN_MOVE and len(planner.log) == 2  # nothing was recorded
