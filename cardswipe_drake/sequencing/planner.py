"""The behavioural sequencer of paper §V / Fig. 6, free of physics.

Why one module of about 460 lines: the rules are one state machine over one sequence's moves, and about a third
of it is the checks of its inputs with their messages.

A sequence is a chain of phases (Exp 2: start, insert, slide; Exp 1: slide only). Each phase is
one movement to a destination that the phase's `PhaseModel` picks from 1000 fresh candidates
sampled between the phase's four anchors. The planner is told the outcome of every move and
decides the next one; a physics wrapper (a Drake LeafSystem) executes the moves:

    planner = SequencePlanner(phases, anchors, start_q, learning=True, rng_seed=7, models=models)
    while not planner.done:
        move = planner.next_move()
        planner.report(execute(move))        # MoveOutcome(constrained, read, damaged)
    result = planner.result

Rules (paper §V), with the decisions the paper leaves open:
  1. A phase attempt that is constrained fails; the robot returns to where that attempt started
     and the phase is tried again with a new destination.
  2. If the next phase is constrained `consecutive_next_failures` (10) times in a row, the
     current phase fails too: the robot first undoes the 10th attempt (back to the next phase's
     start), then undoes the current phase (back to its own start) and retries it. "In a row"
     counts constrained attempts of the next phase since its last unconstrained attempt.
     A phase that fails this way was not constrained, so it does not count towards rule 2 for
     the phase before it. The first phase has no phase before it and is simply retried.
  3. When the last phase finishes unconstrained, the sequence is complete. If the card was
     read, every phase of the chain that led there is labelled success; if not, every one is
     labelled failure ("a phase succeeds iff the robot was not constrained and the whole
     sequence triggers a successful card read").
     Decision: a completed sequence ENDS (reason "not_read") rather than retrying the slide
     from the insert point within the same sequence. The paper scores each sequence by whether
     it read the card ("efficiency", and the 5 % / 10 % no-learning rates of Exp 2 are only
     plausible per completed chain); physically the robot still returns to where the slide
     started, but that is the start of the next sequence, which the experiment runner sets up.
  - A read on a move of the last phase ends the sequence as a success even if the detector
    fired late in that move: the reader only reports once the stripe has crossed the head, so
    the swipe achieved the task (Fig. 6: "a sequence succeeds iff the card was read during the
    execution of its slide behaviour"). Reads during other moves (earlier phases, returns)
    are logged and ignored.
  - Damage (the experimenter interrupts) ends the sequence as failed at once; the move in
    progress and the chain so far are labelled failure, as rule 3 would have labelled a
    sequence that ended without a read.
  - An attempt reported `unplannable` (its tool path had no IK solution from where the arm
    stood, so the sequencer never sent it) fails as a constrained one does under rules 1 and
    2, with no return: the arm did not move. It counts as an attempt, not a detector firing.
  - At most `max_attempts` phase moves per sequence (returns are not counted; each attempt
    causes at most two returns). When the bound is hit the sequence ends with reason "bound"
    and the chain is left unlabelled, since nobody knows whether it would have read.

Every label goes to the phase's `PhaseModel` the moment it is known (constrained failures at
once, chain labels at the end of the sequence). The models are passed in so that the runner
carries them across trials. Return moves are not learned: they retrace a phase move
backwards, so the wrapper can tell them apart by `Move.kind`.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from cardswipe_drake.scenario import SequencerConfig
from cardswipe_drake.sequencing.learner import PhaseModel, make_phase_models, sample_candidates
from cardswipe_drake.value_checks import checked_int

PHASE_MOVE = "phase"
RETURN_MOVE = "return"

REASON_READ = "read"
REASON_NOT_READ = "not_read"
REASON_DAMAGED = "damaged"
REASON_BOUND = "bound"

# The defaults are the scenario's `sequencer` section (one source of truth); the trial runner passes its values.
_SEQUENCER_DEFAULTS = SequencerConfig()


class PlannerInputError(ValueError):
    """A planner argument or reported outcome has the wrong type, shape or value."""


@dataclass(frozen=True, eq=False)
class Move:
    """One movement for the physics wrapper to execute, in joint space (radians).

    kind: PHASE_MOVE (a learned phase attempt) or RETURN_MOVE (backtracking, not learned).
    phase: the phase attempted, or for a return the phase whose move is being undone.
    origin: where the move is planned to start. After a constrained stop the robot is short of
        the previous destination, so the wrapper should start from the measured position.
    destination: where the move should end.
    move_index: index among all moves of this sequence, from 0.
    attempt_index: for a phase move, how many earlier attempts of this phase the sequence has
        made (0 = first attempt); for a return, the attempt_index of the move it undoes.
    """

    kind: str
    phase: str
    origin: np.ndarray
    destination: np.ndarray
    move_index: int
    attempt_index: int

    @property
    def is_return(self) -> bool:
        return self.kind == RETURN_MOVE

    @property
    def is_phase(self) -> bool:
        return self.kind == PHASE_MOVE


@dataclass(frozen=True, eq=False)
class MoveOutcome:
    """What happened during one move.

    constrained: the constraint detector fired (and stopped the move).
    read: the card reader reported a successful read during the move.
    damaged: the card was bent too far (the experimenter would interrupt).
    final_q: optional measured joint positions at the end of the move, kept for the record.
    unplannable: the phase move's tool path had no solution on the arm's IK branch from where the arm stood, so it
        was never sent: the attempt fails as a constrained one does (rules 1 and 2), with nothing to undo.
    """

    constrained: bool = False
    read: bool = False
    damaged: bool = False
    final_q: Optional[np.ndarray] = None
    unplannable: bool = False


@dataclass(eq=False)
class MoveRecord:
    """A move, its outcome, and the label its phase got (None: return move or never labelled)."""

    move: Move
    outcome: MoveOutcome
    label: Optional[bool] = None

    def to_dict(self) -> dict:
        """Plain JSON-ready dict; the keys match the columns of `records.TrialStore`'s moves."""
        final_q = self.outcome.final_q
        return {
            "move_index": self.move.move_index,
            "kind": self.move.kind,
            "phase": self.move.phase,
            "attempt_index": self.move.attempt_index,
            "origin": [float(x) for x in self.move.origin],
            "destination": [float(x) for x in self.move.destination],
            "final_q": None if final_q is None else [float(x) for x in final_q],
            "constrained": self.outcome.constrained,
            "read": self.outcome.read,
            "damaged": self.outcome.damaged,
            "label": self.label,
        }


@dataclass(frozen=True, eq=False)
class SequenceResult:
    """How a sequence ended.

    success: the card was read during a last-phase move and not damaged.
    read: the card was read during a last-phase move (counted reads only).
    reason: REASON_READ, REASON_NOT_READ, REASON_DAMAGED or REASON_BOUND.
    detector_firings: number of moves (phase or return) that reported `constrained`.
    unplannable_moves: number of phase attempts that had no tool path from where the arm stood (never sent).
    """

    success: bool
    read: bool
    reason: str
    damaged: bool
    bound_hit: bool
    n_moves: int
    n_attempts: int
    detector_firings: int
    moves: tuple = field(default_factory=tuple)
    unplannable_moves: int = 0

    def moves_as_dicts(self) -> list[dict]:
        return [record.to_dict() for record in self.moves]


@dataclass
class _ChainLink:
    """A phase move that finished unconstrained and is part of the current path."""

    phase_index: int
    log_index: int


@dataclass(frozen=True)
class _PlannedReturn:
    phase: str
    origin: np.ndarray
    destination: np.ndarray
    attempt_index: int


def _read_only_copy(q: np.ndarray) -> np.ndarray:
    """Moves are shared with the wrapper and the log; nobody may edit a destination in place."""
    q = np.array(q, dtype=float)
    q.setflags(write=False)
    return q


def _check_bool(value, name: str) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise PlannerInputError(f"{name}: expected a bool, got {value!r}")
    return bool(value)


def _check_positive_int(value, name: str) -> int:
    return checked_int(value, name, 1, PlannerInputError)


class SequencePlanner:
    """Plans one behavioural sequence (paper §V, Fig. 6); see the module docstring for the rules.

    Args:
        phases: phase names in order, e.g. ["start", "insert", "slide"] or ["slide"].
        anchors: phase name -> (4, n_joints) anchor corners in cyclic order, radians.
        start_q: (n_joints,) joint positions where the sequence starts, radians.
        learning: False -> every phase picks its destination uniformly among the candidates.
        rng_seed: seed of the planner's numpy Generator (candidates and tie-breaks).
        max_attempts: bound on phase moves per sequence.
        consecutive_next_failures: rule 2's "10 times in a row".
        models: phase name -> PhaseModel carried across trials; None creates fresh ones.
            Their `learning` flag must equal `learning`.
        n_candidates: candidates sampled per phase attempt (paper: 1000).
    """

    def __init__(self, phases, anchors, start_q, learning: bool, rng_seed,
                 max_attempts: int = _SEQUENCER_DEFAULTS.max_moves,
                 consecutive_next_failures: int = _SEQUENCER_DEFAULTS.consecutive_next_failures,
                 models: Optional[dict] = None, n_candidates: int = _SEQUENCER_DEFAULTS.candidates):
        self._phases = self._check_phases(phases)
        self._start_q = self._check_start_q(start_q)
        self._anchors = self._check_anchors(anchors)
        self._learning = _check_bool(learning, "learning")
        self._max_attempts = _check_positive_int(max_attempts, "max_attempts")
        self._next_failure_limit = _check_positive_int(
            consecutive_next_failures, "consecutive_next_failures")
        self._n_candidates = _check_positive_int(n_candidates, "n_candidates")
        self._models = self._check_models(models)
        if isinstance(rng_seed, (bool, np.random.Generator)) or rng_seed is None:
            raise PlannerInputError(
                f"rng_seed: expected an explicit integer seed (or SeedSequence), got {rng_seed!r}")
        try:
            self._rng = np.random.default_rng(rng_seed)
        except (TypeError, ValueError) as error:
            raise PlannerInputError(f"rng_seed: not a valid numpy seed ({error})") from error

        self._chain: list[_ChainLink] = []
        self._returns: deque[_PlannedReturn] = deque()
        self._consecutive_constrained = [0] * len(self._phases)
        self._attempts_per_phase = [0] * len(self._phases)
        self._n_attempts = 0
        self._detector_firings = 0
        self._unplannable = 0
        self._counted_read = False
        self._log: list[MoveRecord] = []
        self._pending: Optional[Move] = None
        self._result: Optional[SequenceResult] = None

    # --- public API ----------------------------------------------------------------------------
    @property
    def phases(self) -> list[str]:
        return list(self._phases)

    @property
    def models(self) -> dict[str, PhaseModel]:
        return dict(self._models)

    @property
    def done(self) -> bool:
        return self._result is not None

    @property
    def result(self) -> Optional[SequenceResult]:
        """The SequenceResult once `done`, else None."""
        return self._result

    @property
    def log(self) -> list[MoveRecord]:
        """Every reported move so far, in order, with labels as far as they are known."""
        return list(self._log)

    @property
    def pending_move(self) -> Optional[Move]:
        """The move handed out by `next_move` and not yet reported, if any."""
        return self._pending

    def next_move(self) -> Move:
        """The move to execute now. Repeated calls before `report` return the same move."""
        if self.done:
            raise RuntimeError("next_move: the sequence is done; read `result` instead")
        if self._pending is None:
            self._pending = self._plan_return() if self._returns else self._plan_phase_attempt()
        return self._pending

    def report(self, outcome: MoveOutcome) -> None:
        """Tells the planner how the pending move ended and updates plan and models."""
        if self._pending is None:
            raise RuntimeError("report: no move is pending; call next_move() first")
        outcome = self._check_outcome(outcome)
        if outcome.unplannable and not self._pending.is_phase:
            raise PlannerInputError("outcome.unplannable: only a phase move can be reported unplannable (a return "
                                    "retraces the way the arm came)")
        move, self._pending = self._pending, None
        self._log.append(MoveRecord(move, outcome))
        if outcome.constrained:
            self._detector_firings += 1
        if move.is_phase:
            self._n_attempts += 1
            self._attempts_per_phase[self._phase_index(move.phase)] += 1
        if outcome.unplannable:
            self._unplannable += 1
        if outcome.damaged:
            self._end_damaged(move, outcome)
        elif move.is_phase:
            self._after_phase_attempt(move, outcome)
        if not self.done and self._n_attempts >= self._max_attempts:
            self._finish(REASON_BOUND)

    # --- planning --------------------------------------------------------------------------------
    def _current_origin(self) -> np.ndarray:
        if not self._chain:
            return self._start_q
        return self._log[self._chain[-1].log_index].move.destination

    def _plan_phase_attempt(self) -> Move:
        phase_index = len(self._chain)
        phase = self._phases[phase_index]
        candidates = sample_candidates(self._anchors[phase], self._n_candidates, self._rng)
        choice = self._models[phase].choose(candidates, self._rng)
        return Move(kind=PHASE_MOVE, phase=phase, origin=_read_only_copy(self._current_origin()),
                    destination=_read_only_copy(candidates[choice]), move_index=len(self._log),
                    attempt_index=self._attempts_per_phase[phase_index])

    def _plan_return(self) -> Move:
        planned = self._returns.popleft()
        return Move(kind=RETURN_MOVE, phase=planned.phase, origin=planned.origin,
                    destination=planned.destination, move_index=len(self._log),
                    attempt_index=planned.attempt_index)

    def _queue_undo(self, move: Move) -> None:
        self._returns.append(_PlannedReturn(move.phase, move.destination, move.origin,
                                            move.attempt_index))

    # --- rules -----------------------------------------------------------------------------------
    def _after_phase_attempt(self, move: Move, outcome: MoveOutcome) -> None:
        phase_index = self._phase_index(move.phase)
        is_last_phase = phase_index == len(self._phases) - 1
        log_index = len(self._log) - 1
        if is_last_phase and outcome.read:
            self._counted_read = True
            self._chain.append(_ChainLink(phase_index, log_index))
            self._label_chain(True)
            self._finish(REASON_READ)
        elif outcome.constrained or outcome.unplannable:
            self._fail_constrained_attempt(move, phase_index, log_index, moved=not outcome.unplannable)
        else:
            self._consecutive_constrained[phase_index] = 0
            self._chain.append(_ChainLink(phase_index, log_index))
            if is_last_phase:
                self._label_chain(False)
                self._finish(REASON_NOT_READ)

    def _fail_constrained_attempt(self, move: Move, phase_index: int, log_index: int, moved: bool = True) -> None:
        """Rule 1, and rule 2 when this was the limit-th constrained attempt in a row. `moved` False: the attempt
        was never sent (unplannable), so there is no way back to retrace."""
        self._label(log_index, False)
        if moved:
            self._queue_undo(move)
        self._consecutive_constrained[phase_index] += 1
        if phase_index == 0 or self._consecutive_constrained[phase_index] < self._next_failure_limit:
            return
        self._consecutive_constrained[phase_index] = 0
        previous = self._chain.pop()
        self._label(previous.log_index, False)
        self._queue_undo(self._log[previous.log_index].move)

    def _end_damaged(self, move: Move, outcome: MoveOutcome) -> None:
        if move.is_phase and move.phase == self._phases[-1] and outcome.read:
            self._counted_read = True
        if move.is_phase:
            self._label(len(self._log) - 1, False)
        self._label_chain(False)
        self._finish(REASON_DAMAGED)

    def _label(self, log_index: int, success: bool) -> None:
        record = self._log[log_index]
        record.label = success
        self._models[record.move.phase].record(record.move.destination, success)

    def _label_chain(self, success: bool) -> None:
        for link in self._chain:
            if self._log[link.log_index].label is None:
                self._label(link.log_index, success)

    def _finish(self, reason: str) -> None:
        self._returns.clear()
        self._result = SequenceResult(
            success=reason == REASON_READ, read=self._counted_read, reason=reason,
            damaged=reason == REASON_DAMAGED, bound_hit=reason == REASON_BOUND,
            n_moves=len(self._log), n_attempts=self._n_attempts,
            detector_firings=self._detector_firings, moves=tuple(self._log), unplannable_moves=self._unplannable)

    # --- validation ------------------------------------------------------------------------------
    def _phase_index(self, phase: str) -> int:
        return self._phases.index(phase)

    @staticmethod
    def _check_phases(phases) -> list[str]:
        if isinstance(phases, str):
            raise PlannerInputError(f"phases: expected a list of phase names, got the string {phases!r}")
        phases = list(phases)
        if not phases or not all(isinstance(p, str) and p for p in phases) \
                or len(set(phases)) != len(phases):
            raise PlannerInputError(
                f"phases: expected a non-empty list of distinct non-empty names, got {phases!r}")
        return phases

    @staticmethod
    def _check_start_q(start_q) -> np.ndarray:
        start_q = np.array(start_q, dtype=float)
        if start_q.ndim != 1 or start_q.size == 0 or not np.all(np.isfinite(start_q)):
            raise PlannerInputError(
                f"start_q: expected a finite 1-D joint vector, got {np.shape(start_q)}")
        start_q.setflags(write=False)
        return start_q

    def _check_anchors(self, anchors) -> dict[str, np.ndarray]:
        if not isinstance(anchors, dict):
            raise PlannerInputError(
                f"anchors: expected a dict phase -> (4, n_joints) array, got {type(anchors).__name__}")
        missing = [p for p in self._phases if p not in anchors]
        if missing:
            raise PlannerInputError(f"anchors: no anchors for phase(s) {missing}")
        checked = {}
        for phase in self._phases:
            corners = np.array(anchors[phase], dtype=float)
            if corners.shape != (4, self._start_q.size) or not np.all(np.isfinite(corners)):
                raise PlannerInputError(
                    f"anchors[{phase!r}]: expected finite shape (4, {self._start_q.size}) "
                    f"to match start_q, got {corners.shape}")
            checked[phase] = corners
        return checked

    def _check_models(self, models) -> dict[str, PhaseModel]:
        if models is None:
            return make_phase_models(self._phases, self._learning)
        if not isinstance(models, dict):
            raise PlannerInputError(
                f"models: expected a dict phase -> PhaseModel, got {type(models).__name__}")
        for phase in self._phases:
            model = models.get(phase)
            if not isinstance(model, PhaseModel):
                raise PlannerInputError(f"models[{phase!r}]: expected a PhaseModel, got {model!r}")
            if model.learning != self._learning:
                raise PlannerInputError(
                    f"models[{phase!r}]: learning={model.learning} but the planner has "
                    f"learning={self._learning}")
        return {phase: models[phase] for phase in self._phases}

    def _check_outcome(self, outcome) -> MoveOutcome:
        if not isinstance(outcome, MoveOutcome):
            raise PlannerInputError(
                f"outcome: expected a MoveOutcome, got {type(outcome).__name__}")
        for name in ("constrained", "read", "damaged", "unplannable"):
            _check_bool(getattr(outcome, name), f"outcome.{name}")
        if outcome.final_q is not None:
            final_q = np.asarray(outcome.final_q, dtype=float)
            if final_q.shape != self._start_q.shape:
                raise PlannerInputError(
                    f"outcome.final_q: expected shape {self._start_q.shape}, got {final_q.shape}")
        return outcome
