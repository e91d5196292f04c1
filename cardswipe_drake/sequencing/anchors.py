"""The twelve anchor points of the paper's Fig. 5, by Drake's InverseKinematics (paper §V).

In the paper a person backdrove the WAM until "the middle of the bottom part of the card" sat at each of twelve
points and recorded the joint angles: four for the start ("about 10-15 cm away from the board", "a rectangle of
roughly the same size as the card reader"), four for the insert and four for the slide ("about 1 cm away from
the four corners of the two opposite sides of the card reader"). Here the points are placed in the reader frame
R from the scenario's reader and solved for with `poses.solve_card_pose`, so they follow the reader wherever the
scenario puts it. Each phase's four joint vectors are the corners, in cyclic order, of the joint-space region
that `learner.sample_candidates` samples destinations from.

The point placed is the card frame C's origin (the middle of the card's bottom edge), its orientation the
seated one of `poses.card_pose_in_world`: length along the slot, height out of the slot, stripe facing the
head. Since the card's edge midpoint is also the card's centre along the slot, x_R below is where the card's
centre is. Offsets are those of `AnchorsConfig` (defaults in brackets); L = reader.body_length (90 mm).

Top-down slide (``direction="down"``): entry end = the top end (x_R = +L/2), exit end = the bottom end.
Bottom-up (``"up"``): the mirror image in x_R, the card in the same orientation.

  Side view (y_R into the page), top-down; o = the card's bottom-edge midpoint at an anchor:

     z_R [mm]
      ^
  116 +                o-------------------------o  start S: start_distance [125 mm] out from the board,
      :                                               x_R = +55 +- start_length/2 [45], y_R +- 13 (not drawn)
   18 +   o   +=====================+       o       top face (z_R = depth): insert I and slide Z upper corners
      |   |   |   slot, head at 0   |       |         [insert_z_high, slide_z_high: 18]
    0 +---|---+---------------------+-------|---    slot floor (a seated card's edge)
   -9 +===o=================================o====   board (z_R = depth - body_height): lower corners [-9]
         -55 -45         0         +45     +55   -> x_R [mm]: card centre end_offset [10] beyond each end

  End view of the insert (or slide) rectangle, x_R out of the page: the end face of the reader.

     z_R
      ^
   18 + I3 o######|  |######o I2   wall tops at |y_R| >= gap/2 [0.6 mm]; the corners at y_R = -+13 mm
      |    ######|  |######         [insert_half_width, slide_half_width]
    0 +    ######+--+######         slot floor
   -9 + I0 o=================o I1   board
      +----+-----+--+------+----> y_R
         -13  -0.6 +0.6   +13 mm

Why these numbers (the paper's text, §V; the narrow reading of sessions 1-2 is scenarios/narrow-anchors.yaml):
  * insert and slide: "the card was about 1 cm away from the four corners of the two opposite sides of the card
    reader". The corners of the reader's end face (26 x 27 mm) span the regions, so almost all of them put the
    card's edge outside the 1.2 mm gap: on a wall top, on the board, or bent across a wall (Fig. 7's failure).
    What the robot can learn is where in that face the gap is: a 0.76 mm card fits a 1.2 mm gap with
    +-0.22 mm to spare. The insert is a straight line of the edge from the start point
    (tasks.card_swipe.STRAIGHT_PHASES); where it crosses the top face depends on both destinations.
  * x: the card's centre 1 cm OUTSIDE each end. At the insert the card's bottom edge is then in the slot over
    the 33 mm from x_R = 12 mm to the end, and the head (x_R = 0) is 12 mm short of the card's leading corner,
    so the swipe starts before the encoded region (a pass that begins inside it can never read, reader.py).
    At the slide's end the whole card has passed the head (its trailing corner 12 mm past it) while 33 mm of
    its edge is still in the gap. One centimetre inside the ends instead would put the head 0.4 mm inside the
    encoded region at the insert: no read, ever.
  * start: the reader's face (90 x 26 mm) 12.5 cm out from the board, centred straight out from the insert
    region, so the insert move comes mostly along -z_R.
"""

from __future__ import annotations

import dataclasses as dc
from typing import Dict, Optional

import numpy as np
from pydrake.geometry import Rgba

from cardswipe_drake.world.poses import IkError, card_pose_in_world, solve_card_pose
from cardswipe_drake.world.robot import WAM_HOME
from cardswipe_drake.scenario import AnchorError, AnchorsConfig, check_geometry

DIRECTIONS = ("down", "up")
PHASES = ("start", "insert", "slide")
PHASE_COLOURS = {"start": Rgba(0.15, 0.45, 0.95, 1.0), "insert": Rgba(0.95, 0.55, 0.1, 1.0),
                 "slide": Rgba(0.15, 0.75, 0.3, 1.0)}

# The geometry is the scenario's `anchors` section (scenario.AnchorsConfig), so a scenario file or
# `--set anchors.insert_z_high=...` moves the anchors of the sequencer, the calibration and `cardswipe anchors`
# alike. Its checks live with the scenario.


@dc.dataclass
class Anchors:
    """The anchors of one slide direction.

    phases: phase -> (4, 7) WAM joint angles (rad), corners in cyclic order (what learner.sample_candidates and
        planner.SequencePlanner take).
    points_R: phase -> (4, 3) the card's bottom-edge midpoint at each corner, in the reader frame R (m).
    """

    direction: str
    phases: Dict[str, np.ndarray]
    points_R: Dict[str, np.ndarray]
    geometry: AnchorsConfig = dc.field(default_factory=AnchorsConfig)  # where they were placed

    @property
    def variant(self) -> str:
        """The Task interface's name for the direction (tasks.base.Anchors)."""
        return self.direction

    @property
    def points_T(self) -> Dict[str, np.ndarray]:
        """The Task interface's name for points_R: the card task's target frame T is the reader frame R."""
        return self.points_R

    def to_dict(self) -> dict:
        """JSON-ready: joint angles in rad, points in mm."""
        return dict(direction=self.direction,
                    phases={p: np.round(q, 6).tolist() for p, q in self.phases.items()},
                    points_R_mm={p: np.round(1e3 * x, 3).tolist() for p, x in self.points_R.items()})


def _check_direction(direction: str) -> float:
    if direction not in DIRECTIONS:
        raise AnchorError(f"direction = {direction!r}: expected one of {', '.join(DIRECTIONS)}")
    return 1.0 if direction == "down" else -1.0


def _rectangle(centre, axis_a, half_a, axis_b, b_low, b_high) -> np.ndarray:
    """Four corners in cyclic order: (a-, b_low), (a+, b_low), (a+, b_high), (a-, b_high)."""
    centre, axis_a, axis_b = (np.asarray(v, dtype=float) for v in (centre, axis_a, axis_b))
    return np.array([centre + sa * half_a * axis_a + b * axis_b
                     for sa, b in ((-1, b_low), (1, b_low), (1, b_high), (-1, b_high))])


def anchor_targets_in_reader(reader, direction: str = "down",
                             geometry: Optional[AnchorsConfig] = None) -> Dict[str, np.ndarray]:
    """phase -> (4, 3) card bottom-edge midpoints in R for `reader` (a scenario.ReaderConfig); no IK.
    `geometry` defaults to the scenario's default `anchors` section."""
    sign = _check_direction(direction)
    g = check_geometry(AnchorsConfig() if geometry is None else geometry)
    x, y, z = np.eye(3)
    x_insert = sign * (reader.body_length / 2 + g.end_offset)
    x_slide = -sign * (reader.body_length / 2 + g.end_offset)
    z_board = reader.depth - reader.body_height
    start = _rectangle([x_insert, 0.0, z_board + g.start_distance], x, g.start_length / 2,
                       y, -g.start_width / 2, g.start_width / 2)
    insert = _rectangle([x_insert, 0.0, 0.0], y, g.insert_half_width, z, g.insert_z_low, g.insert_z_high)
    slide = _rectangle([x_slide, 0.0, 0.0], y, g.slide_half_width, z, g.slide_z_low, g.slide_z_high)
    return {"start": start, "insert": insert, "slide": slide}


def compute_anchors(station, direction: str = "down", geometry: Optional[AnchorsConfig] = None,
                    q_seed=None) -> Anchors:
    """The twelve anchors for `direction` ("down": top-down slides, "up": bottom-up) on station's reader,
    placed by `geometry` (default: the station scenario's `anchors` section).

    Solved start -> insert -> slide, each corner seeded from the previous solution (the first from q_seed,
    default robot.WAM_HOME), so all twelve lie on one IK branch and joint-space interpolation between them
    moves the card smoothly. Raises poses.IkError naming the corner that cannot be reached."""
    geometry = check_geometry(station.scenario.anchors if geometry is None else geometry)
    targets = anchor_targets_in_reader(station.scenario.reader, direction, geometry)
    q = np.array(WAM_HOME if q_seed is None else q_seed, dtype=float)
    if q.shape != (7,) or not np.all(np.isfinite(q)):
        raise AnchorError(f"q_seed: expected 7 finite joint angles (rad), got {q_seed!r}")
    phases = {}
    for phase in PHASES:
        corners = []
        for i, p_R in enumerate(targets[phase]):
            try:
                q = solve_card_pose(station, card_pose_in_world(station, p_R), q)
            except IkError as e:
                raise IkError(f"{direction} anchor {phase}[{i}] at p_R = {np.round(1e3 * p_R, 1)} mm: {e}") from None
            corners.append(q)
        phases[phase] = np.array(corners)
    return Anchors(direction=direction, phases=phases, points_R=targets, geometry=geometry)


def anchor_points_in_world(anchors: Anchors, station) -> Dict[str, np.ndarray]:
    """phase -> (4, 3) the anchors' card bottom-edge midpoints in the world frame (m)."""
    X_WR = station.workcell.X_WR
    return {phase: (X_WR @ points.T).T for phase, points in anchors.points_R.items()}
