"""Where a phase's moves were aimed, and what came of each: the map of a run's destinations on the reader's face.

The robot learns in joint space, but whether a slide can read is decided by where it puts the card's edge
relative to the gap. This module turns a run's stored moves (records.TrialStore) into the card's bottom-edge
midpoint at each destination, in the reader frame R, with the move's outcome, and draws them over the reader's
end face: the map that says why a reading of the anchors (issue: the paper's end-face regions against the
narrow ones) can or cannot learn.

Outcomes, one per phase move, first match wins: "read" (the move read the card), "damaged" (the experimenter
stopped the trial: bent or forced out), "stopped" (the detector fired), "not read" (it ran to its end and
nothing was read, or a later phase failed).
"""

from __future__ import annotations

import dataclasses as dc
import os
from pathlib import Path
from typing import Dict, Sequence, Union

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from cardswipe_drake.world.poses import card_edge_in_reader
from cardswipe_drake.experiments.records import TrialStore
from cardswipe_drake.scenario import ReaderConfig

OUTCOMES = ("read", "damaged", "stopped", "not read")
OUTCOME_STYLE = {"read": ("o", "#2ca02c"), "damaged": ("x", "#d62728"), "stopped": ("s", "#ff7f0e"),
                 "not read": (".", "#7f7f7f")}


class DestinationMapError(ValueError):
    """Bad input to the destination map; the message names the argument."""


@dc.dataclass
class Destinations:
    """One phase's moves of one condition.

    points_R: (n, 3) the card's bottom-edge midpoint at each destination, in R (m), flat-card kinematics.
    outcomes: n labels from OUTCOMES. trial_index: (n,) the trial each move belongs to.
    """

    condition: str
    phase: str
    points_R: np.ndarray
    outcomes: list
    trial_index: np.ndarray

    def counts(self) -> Dict[str, int]:
        return {o: int(sum(1 for x in self.outcomes if x == o)) for o in OUTCOMES}

    def fraction_in(self, half_width: float, z_low: float, z_high: float) -> float:
        """Fraction of destinations with |y_R| <= half_width and z_low <= z_R <= z_high (m)."""
        if not len(self.outcomes):
            return float("nan")
        y, z = self.points_R[:, 1], self.points_R[:, 2]
        return float(np.mean((np.abs(y) <= half_width) & (z >= z_low) & (z <= z_high)))


def move_outcome(move: dict) -> str:
    """One stored move's outcome label (see the module docstring)."""
    if move["read"]:
        return "read"
    if move["damaged"]:
        return "damaged"
    if move["constrained"]:
        return "stopped"
    return "not read"


def load_destinations(store: TrialStore, station, condition: str, phase: str = "slide") -> Destinations:
    """The destinations of `phase`'s moves (not returns) in `condition`, placed by forward kinematics on
    `station` (any station of the run's scenario: only its plant and reader pose are used)."""
    if condition not in store.conditions():
        raise DestinationMapError(f"condition = {condition!r}: not in the store (it holds "
                                  f"{', '.join(store.conditions()) or 'nothing'})")
    context = station.plant.CreateDefaultContext()
    points, outcomes, trials = [], [], []
    for trial in store.load_trials(condition):
        for move in trial.moves:
            if move["kind"] != "phase" or move["phase"] != phase:
                continue
            points.append(card_edge_in_reader(station, move["destination"], context))
            outcomes.append(move_outcome(move))
            trials.append(trial.trial_index)
    return Destinations(condition=condition, phase=phase, points_R=np.array(points).reshape(-1, 3),
                        outcomes=outcomes, trial_index=np.array(trials, dtype=int))


def plot_destination_map(maps: Sequence[Destinations], reader: ReaderConfig, out_path: Union[str, os.PathLike],
                         card_thickness: float = 0.76e-3) -> Path:
    """One panel per Destinations: the end face of the reader (board to top face, wall to wall), the gap,
    the card's clearance in it, and each destination's (y_R, z_R) marked by its outcome. Writes a PNG."""
    if not maps:
        raise DestinationMapError("maps: expected at least one Destinations")
    figure = Figure(figsize=(4.6 * len(maps), 4.4), dpi=130, layout="constrained")
    FigureCanvasAgg(figure)
    axes_row = figure.subplots(1, len(maps), squeeze=False)[0]
    mm = 1e3
    z_board = reader.depth - reader.body_height
    for axes, m in zip(axes_row, maps):
        # The end face: two wall blocks either side of the gap, above the board.
        for sign in (-1, 1):
            x0 = min(sign * reader.gap / 2, sign * reader.body_width / 2)
            axes.add_patch(Rectangle((x0 * mm, 0.0), (reader.body_width - reader.gap) / 2 * mm, reader.depth * mm,
                                     facecolor="#e8e8e8", edgecolor="#999999", lw=0.8))
        axes.add_patch(Rectangle((-reader.body_width / 2 * mm, z_board * mm), reader.body_width * mm, -z_board * mm,
                                 facecolor="#d0d0d0", edgecolor="#999999", lw=0.8))
        clearance = reader.gap / 2 - card_thickness / 2
        axes.add_patch(Rectangle((-clearance * mm, 0.0), 2 * clearance * mm, reader.depth * mm,
                                 facecolor="#b3d9ff", edgecolor="none", alpha=0.8, label="card fits the gap"))
        counts = m.counts()
        for outcome in reversed(OUTCOMES):
            chosen = [i for i, o in enumerate(m.outcomes) if o == outcome]
            if not chosen:
                continue
            marker, colour = OUTCOME_STYLE[outcome]
            p = m.points_R[chosen] * mm
            axes.scatter(p[:, 1], p[:, 2], marker=marker, c=colour, s=22 if outcome == "read" else 14,
                         label=f"{outcome} ({counts[outcome]})", zorder=3)
        axes.set_xlim(-reader.body_width / 2 * mm - 3, reader.body_width / 2 * mm + 3)
        axes.set_ylim(z_board * mm - 3, reader.depth * mm + 4)
        axes.set_aspect("equal")
        axes.set_xlabel("y_R across the gap [mm]")
        axes.set_ylabel("z_R above the slot floor [mm]")
        axes.set_title(f"{m.condition}: {len(m.outcomes)} {m.phase} destinations", fontsize=9)
        axes.legend(fontsize=7, loc="upper right", framealpha=0.9)
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out_path, format="png")
    return out_path
