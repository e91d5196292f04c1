"""Inspecting a trial in Meshcat: the camera on the reader and the card, and what the physics and the method see.

A robotics researcher who opens a replay wants to see *why* a trial went the way it did, not read its JSON:

- **Framing** (`frame_camera`): two preset views from the scenario's reader pose. "reader" looks at the slot's
  side and mouth from beside the reader (the card, the head wall, the hand); "slot" looks down along the slot
  (x_R), so the 1.2 mm gap and the card's bend across it are visible. Live, two Meshcat buttons switch between
  them; in a replay, two buttons in the page do.
- **What the physics sees** (`TrialInspector`, a publish-only LeafSystem): a skin on the card's back face per
  segment, coloured by how far that segment is turned from the gripped top (blue flat, amber at
  damage.max_bend_deg, dark purple beyond); the stripe's track 2 drawn on the stripe face; the head's window
  drawn at the head (a box: the track centre's allowed offset up and down, by the largest stripe gap read).
  The reader is drawn translucent so the gap can be seen into. Contact forces come from Drake's
  ContactVisualizer (station.build_station adds it with every Meshcat).
- **What the method sees**: when the detector fires, a magenta marker (a pin out of the slot) at the card's
  bottom edge, a label with the firing time, and the card's skin red until the next move (the detector's
  latch clears there too); the reader's verdict when a pass ends (the head window green for a read, red
  otherwise, and a text label with the reason, an object named by it); the current move (a text label) and
  its destination as a small frame, and the anchors' regions as translucent boxes. Meshcat draws no text, so
  labels are textured quads (text_label_mesh).
- **A trial you can scrub**: every move boundary is noted (time, phase, return or attempt), and a replay
  written by visualization.meshcat_recording(decorate=inspector.decorate_replay) carries a label over the
  scene with the trial (condition, index, outcome, moves), the current move as the animation plays (also the
  page's title), and the list of move boundaries, each a link that seeks Meshcat's animation timeline there.

The inspector publishes at 50 Hz (INSPECTION_PERIOD), not at the 2 ms step, and it only reads its inputs, so a
station with it simulates the same physics as one without (tests/test_inspection.py compares the records).
Stations get one only when they have a Meshcat (build_station), so trials that neither record nor show run as
before.
"""

import atexit
import hashlib
import json
import shutil
import tempfile
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Cylinder, Mesh, Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from cardswipe_drake.reader.read_model import ReaderStatus
from cardswipe_drake.world.card import card_frame
from cardswipe_drake.reader.stripe import StripeSpec

INSPECT_PREFIX = "/inspect"
INSPECTION_PERIOD = 0.02  # s: 50 Hz is smooth to a person and costs a trial almost nothing (vs 500 Hz steps)

# Camera positions and targets in the reader frame R (x_R up the slot, y_R across the gap, z_R out of the slot
# toward the robot). "reader": beside and in front of the reader on the -y_R side, the side the card's bend
# colours face (the stripe faces the other way) and the head's wall, 0.13 m from the slot so the whole card
# and the reader fit. "slot": above the slot's top end looking down along it, a little off-axis (Meshcat's
# camera keeps world z up, and x_R is world up) and on the side away from the hand.
VIEWS = {
    "reader": (np.array([0.042, -0.10, 0.085]), np.array([0.012, 0.0, 0.012])),
    "slot": (np.array([0.10, -0.008, 0.014]), np.array([0.0, 0.0, 0.010])),
}
VIEW_BUTTONS = {"Reader view": "reader", "Slot view": "slot"}
READER_OPACITY = 0.35  # the reader's walls, so the card and the head inside the 18 mm deep slot show through
# The reader's visual geometry as MeshcatVisualizer names it (prefix "visual", scoped names split on "::"); the
# property goes on the leaves, since a replay sets a group's properties before its children exist.
READER_VISUALS = tuple(f"/drake/visual/card_reader/reader_body/card_reader/{name}_visual"
                       for name in ("base", "wall_minus", "wall_plus"))

DETECTOR_RED = Rgba(0.90, 0.05, 0.05, 1.0)
MARKER_MAGENTA = Rgba(1.0, 0.0, 0.85, 1.0)  # not the red of the card it marks
READ_GREEN = Rgba(0.10, 0.80, 0.20, 0.8)
FAILED_RED = Rgba(0.90, 0.10, 0.10, 0.8)
HEAD_IDLE = Rgba(1.00, 0.75, 0.10, 0.45)
TRACK_CYAN = Rgba(0.10, 0.75, 0.90, 1.0)
PHASE_COLOURS = {"start": Rgba(0.2, 0.4, 1.0, 0.18), "insert": Rgba(1.0, 0.55, 0.1, 0.22),
                 "slide": Rgba(0.2, 0.8, 0.3, 0.22)}
_BEND_FLAT = np.array([0.25, 0.45, 0.95])
_BEND_LIMIT = np.array([1.00, 0.70, 0.05])
_BEND_BEYOND = np.array([0.35, 0.05, 0.40])
_SKIN = 0.05e-3  # m: overlay thickness, and its standoff from the card's face
MARKER_RADIUS = 3.5e-3
PIN_LENGTH = 0.035  # m: the marker's pin, out of the slot along z_R, so a marker deep in the gap shows
TRIAD_LENGTH, TRIAD_RADIUS = 0.02, 0.6e-3


# Meshcats whose recording is on (visualization.meshcat_recording tells): colours are animated through the
# recording itself, since Meshcat's "color" property is not an animatable track (three.js binds the track to
# the path's group, which has no colour); the mesh's "material.color" is.
_RECORDING: set = set()
_FRAMED: Dict[int, str] = {}  # id(meshcat) -> the view its camera was last framed on by an inspector


def recording_started(meshcat: Meshcat) -> None:
    _RECORDING.add(id(meshcat))


def recording_stopped(meshcat: Meshcat) -> None:
    _RECORDING.discard(id(meshcat))


# A label's frame L in R: the text along -z_R (left to right seen from the reader view's -y_R side), its top
# up the slot (x_R, world up), facing -y_R.
_R_RL = RotationMatrix(np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]))
_LABEL_DIR: Dict[str, str] = {}  # "dir" -> this process's folder of label meshes (OBJ, MTL, PNG)
LABEL_HEIGHT = 0.006  # m: a label's height in the scene (its width follows the text)


def text_label_mesh(text: str, background: Rgba) -> Mesh:
    """A flat textured quad showing `text` (white on `background`), for Meshcat, which draws no text itself.

    The quad lies in its frame's x-z plane facing -y, the text along +x and its top toward +z; the files live
    in a temporary folder for the process (Meshcat reads them when the object is set, and replays embed them)."""
    folder = _LABEL_DIR.get("dir")
    if folder is None:
        folder = _LABEL_DIR["dir"] = tempfile.mkdtemp(prefix="cardswipe-labels-")
        atexit.register(shutil.rmtree, folder, ignore_errors=True)  # Meshcat has read them by then
    rgb = (background.r(), background.g(), background.b())
    stem = "label_" + hashlib.sha1(f"{text}|{rgb}".encode()).hexdigest()[:16]
    obj = Path(folder) / f"{stem}.obj"
    if not obj.exists():
        # matplotlib only here: a run without labels does not pay for its import.
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        width_px = 256
        while width_px < 19 * len(text) + 24 and width_px < 2048:
            width_px *= 2  # power-of-two textures (a 400 x 100 one rendered black in headless chromium)
        figure = Figure(figsize=(width_px / 100, 0.64), dpi=100, facecolor=rgb)
        FigureCanvasAgg(figure)
        figure.text(0.5, 0.5, text, ha="center", va="center", fontsize=22, color="white", family="monospace",
                    weight="bold")
        figure.savefig(Path(folder) / f"{stem}.png", facecolor=rgb, format="png")
        w, h = LABEL_HEIGHT * width_px / 64, LABEL_HEIGHT
        (Path(folder) / f"{stem}.mtl").write_text(f"newmtl label\nKd 1 1 1\nmap_Kd {stem}.png\n")
        obj.write_text(f"mtllib {stem}.mtl\n"
                       f"v {-w / 2} 0 {-h / 2}\nv {w / 2} 0 {-h / 2}\nv {w / 2} 0 {h / 2}\nv {-w / 2} 0 {h / 2}\n"
                       "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 -1 0\nusemtl label\nf 1/1/1 2/2/1 3/3/1 4/4/1\n")
    return Mesh(str(obj))


def view_pose(X_WR: RigidTransform, view: str = "reader"):
    """(camera position, target) in the world for a preset view of the reader at X_WR."""
    if view not in VIEWS:
        raise ValueError(f"--view {view!r}: expected one of {', '.join(VIEWS)}")
    camera_R, target_R = VIEWS[view]
    return X_WR @ camera_R, X_WR @ target_R


def frame_camera(meshcat: Meshcat, X_WR: RigidTransform, view: str = "reader") -> None:
    """Points Meshcat's camera at the reader and the card (one of VIEWS)."""
    camera, target = view_pose(X_WR, view)
    meshcat.SetCameraPose(camera, target)


def three_js_position(p_W) -> List[float]:
    """A Drake world point in the browser's three.js coordinates (Meshcat turns Drake's z-up into y-up), as
    `viewer.controls.target` and the camera position hold them."""
    x, y, z = (float(v) for v in p_W)
    return [x, z, -y]


def add_view_buttons(meshcat: Meshcat) -> Dict[str, int]:
    """Meshcat buttons that switch the live view; returns their click counts so far (see poll_view_buttons)."""
    for name in VIEW_BUTTONS:
        meshcat.AddButton(name)
    return {name: meshcat.GetButtonClicks(name) for name in VIEW_BUTTONS}


def poll_view_buttons(meshcat: Meshcat, X_WR: RigidTransform, clicks: Dict[str, int]) -> None:
    """Reframes the camera for a view button clicked since the last poll (clicks is updated in place)."""
    for name, view in VIEW_BUTTONS.items():
        n = meshcat.GetButtonClicks(name)
        if n != clicks.get(name, 0):
            clicks[name] = n
            frame_camera(meshcat, X_WR, view)


def bend_colour(bend_rad: float, max_bend_rad: float) -> Rgba:
    """Blue for a flat segment, amber at the damage threshold (linearly between), dark purple beyond it."""
    fraction = bend_rad / max_bend_rad
    rgb = _BEND_BEYOND if fraction > 1.0 else (1 - fraction) * _BEND_FLAT + fraction * _BEND_LIMIT
    return Rgba(*rgb, 1.0)


def _rotation_angle(R: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


def _rgba_list(c: Rgba) -> List[float]:
    return [c.r(), c.g(), c.b(), c.a()]


def _safe_name(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "_-" else "_" for ch in text)


class TrialInspector(LeafSystem):
    """Draws what the physics and the method see into Meshcat at INSPECTION_PERIOD (see the module docstring).

    Input ports (all read-only; unconnected optional ports turn their overlay off):
      body_poses (abstract vector<RigidTransform>): the plant's body poses.
      move_command (10, optional): the sequencer's [move_id, duration, stoppable, q (7)]: a new move_id is a
        move boundary, q its destination.
      constrained (1, optional): the detector's latch (cleared at each new move).
      detection_time (1, optional): the detector's first_detection_time of its current latch (NaN: clear);
        a new value is a firing, also one that latches again right after a new move cleared the latch.
      reader_status (abstract reader.ReaderStatus, optional): the reader's attempts; a new one is a verdict.
    Python-side settings (display only, never state): SetAnchors, SetPlanner, SetTrialInfo, SetScriptedMove.
    Everything it notes is in `timeline` (move boundaries), `firings` and `verdicts` after a run.
    """

    def __init__(self, meshcat: Meshcat, plant, card, scenario, X_WR: RigidTransform, X_WH: RigidTransform,
                 stripe, view: str = "reader", period: float = INSPECTION_PERIOD, with_buttons: bool = True):
        super().__init__()
        self._meshcat = meshcat
        self._plant = plant
        self._card = card
        self._scenario = scenario
        self._X_WR = X_WR
        self._X_WH = X_WH
        self._stripe = stripe
        view_pose(X_WR, view)  # checks the name
        self._view = view
        self._max_bend = np.radians(scenario.damage.max_bend_deg)
        self._with_buttons = with_buttons
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._command = self.DeclareVectorInputPort("move_command", 10)
        self._constrained = self.DeclareVectorInputPort("constrained", 1)
        self._detection_time = self.DeclareVectorInputPort("detection_time", 1)
        self._reader = self.DeclareAbstractInputPort("reader_status", AbstractValue.Make(
            ReaderStatus(read=False, message=None, attempts=(), last_reason=None, in_pass=False, speed=0.0)))
        self.DeclareInitializationPublishEvent(self._Initialize)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._Publish)
        self._scratch = plant.CreateDefaultContext()  # flat card, for the destination's forward kinematics
        self._wam = plant.GetModelInstanceByName("wam7")
        self._edge_frame = card_frame(plant, card)
        self._top_index = next(s.body_index for s in card.segments if s.parent == "")
        self._edge_segment = next(s for s in card.segments if s.z_range[0] == 0.0 and s.x_range[0] <= 0.0
                                  <= s.x_range[1])
        self._anchor_points_R: Dict[str, np.ndarray] = {}
        self._planner = None
        self._trial_info: Dict[str, object] = {}
        self._scripted = None
        self._clicks: Dict[str, int] = {}
        self._initialized = False
        self._reset_memory()

    # --- settings (display only) ---------------------------------------------------------------
    def SetAnchors(self, points_R: Dict[str, np.ndarray]) -> None:
        """The anchors' card-edge points in R, phase -> (4, 3) (anchors.Anchors.points_R): drawn as regions."""
        self._anchor_points_R = {p: np.asarray(x, dtype=float) for p, x in points_R.items()}

    def SetPlanner(self, planner) -> None:
        """The trial's planner.SequencePlanner: names each move (phase, attempt or return) and the outcome."""
        self._planner = planner

    def SetTrialInfo(self, **info) -> None:
        """What the replay's label names the trial by (e.g. condition, trial, seed)."""
        self._trial_info = dict(info)

    def SetScriptedMove(self, name: str, q_destination) -> None:
        """A scripted run (no sequencer): its name and where it ends."""
        self._scripted = (name, np.asarray(q_destination, dtype=float))

    # --- what a run noted ------------------------------------------------------------------------
    @property
    def segment_colours(self) -> Dict[str, List[float]]:
        """The card segments' bend colours as last drawn, segment name -> [r, g, b, a]."""
        prefix = f"{INSPECT_PREFIX}/card_bend/"
        return {p[len(prefix):]: c for p, c in self._colours.items() if p.startswith(prefix)}

    @property
    def timeline(self) -> List[dict]:
        return list(self._timeline)

    @property
    def firings(self) -> List[dict]:
        return list(self._firings)

    @property
    def verdicts(self) -> List[dict]:
        return list(self._verdicts)

    def _reset_memory(self) -> None:
        self._timeline: List[dict] = []
        self._firings: List[dict] = []
        self._verdicts: List[dict] = []
        self._move_id = None
        self._fired_at = float("nan")
        self._n_attempts = 0
        self._visible: Dict[str, bool] = {}
        self._colours: Dict[str, List[float]] = {}
        self._opened = False

    # --- drawing ---------------------------------------------------------------------------------
    def _Initialize(self, context):
        m = self._meshcat
        self._reset_memory()
        self._initialized = True
        m.Delete(INSPECT_PREFIX)
        if _FRAMED.get(id(m)) != self._view:
            # Once per Meshcat and view: a person watching trial after trial keeps the camera they moved.
            frame_camera(m, self._X_WR, self._view)
            _FRAMED[id(m)] = self._view
        if self._with_buttons:
            self._clicks = add_view_buttons(m)
        c = self._scenario.card
        self._skins = []  # (path, body index, X_B_skin)
        self._tracks = []
        for seg in self._card.segments:
            (x0, x1), (z0, z1) = seg.x_range, seg.z_range
            p_CBo = np.array(seg.p_CBo)
            path = f"{INSPECT_PREFIX}/card_bend/{seg.name}"
            m.SetObject(path, Box(x1 - x0, _SKIN, z1 - z0), bend_colour(0.0, self._max_bend))
            centre_C = np.array([(x0 + x1) / 2, -(c.thickness / 2 + _SKIN), (z0 + z1) / 2])
            self._skins.append((path, seg.body_index, RigidTransform(centre_C - p_CBo)))
            s = self._stripe
            a, b = max(x0, s.region_start_x), min(x1, s.region_end_x)
            if a < b and z0 <= s.track_z <= z1:
                path = f"{INSPECT_PREFIX}/stripe_track/{seg.name}"
                m.SetObject(path, Box(b - a, _SKIN, s.track_width), TRACK_CYAN)
                centre_C = np.array([(a + b) / 2, s.face_y + _SKIN, s.track_z])
                self._tracks.append((path, seg.body_index, RigidTransform(centre_C - p_CBo)))
        # The head's window: the head's 3 mm along the slot, the track centre's allowed offset up and down,
        # and the largest stripe gap the head reads through, from the wall into the gap.
        r = self._scenario.reader
        window = Box(3.0e-3, r.max_stripe_gap, 2 * r.head_window)
        m.SetObject(f"{INSPECT_PREFIX}/head_window", window, HEAD_IDLE)
        m.SetTransform(f"{INSPECT_PREFIX}/head_window", self._X_WH @ RigidTransform([0.0, r.max_stripe_gap / 2, 0.0]))
        m.SetObject(f"{INSPECT_PREFIX}/detector/marker/edge", Sphere(MARKER_RADIUS), MARKER_MAGENTA)
        m.SetObject(f"{INSPECT_PREFIX}/detector/marker/pin", Cylinder(0.4e-3, PIN_LENGTH), MARKER_MAGENTA)
        m.SetTransform(f"{INSPECT_PREFIX}/detector/marker/pin", RigidTransform([0.0, 0.0, PIN_LENGTH / 2]))
        self._add_triad(f"{INSPECT_PREFIX}/destination")
        for phase, points in self._anchor_points_R.items():
            low, high = points.min(axis=0), points.max(axis=0)
            size = np.maximum(high - low, 1.0e-3)  # a rectangle of points is a 1 mm thick box
            path = f"{INSPECT_PREFIX}/anchor_regions/{phase}"
            m.SetObject(path, Box(*size), PHASE_COLOURS.get(phase, Rgba(0.5, 0.5, 0.5, 0.2)))
            m.SetTransform(path, self._X_WR @ RigidTransform((low + high) / 2))
        # Text labels just beyond the reader's top end, facing the reader view: the verdict, and above it the move.
        for name, height in (("reader_verdict", 1.4 * LABEL_HEIGHT), ("move_label", 2.8 * LABEL_HEIGHT),
                             ("detector_label", 4.2 * LABEL_HEIGHT)):
            m.SetTransform(f"{INSPECT_PREFIX}/{name}", self._X_WR @ RigidTransform(
                _R_RL, [r.body_length / 2 + height, -r.body_width / 2, r.depth]))
        for path in (f"{INSPECT_PREFIX}/detector/marker", f"{INSPECT_PREFIX}/destination"):
            self._set_visible(path, False, None)

    def _add_triad(self, path: str) -> None:
        m = self._meshcat
        for axis, colour, R in (("x", Rgba(1, 0, 0, 1), RotationMatrix.MakeYRotation(np.pi / 2)),
                                ("y", Rgba(0, 1, 0, 1), RotationMatrix.MakeXRotation(-np.pi / 2)),
                                ("z", Rgba(0, 0, 1, 1), RotationMatrix())):
            m.SetObject(f"{path}/{axis}", Cylinder(TRIAD_RADIUS, TRIAD_LENGTH), colour)
            m.SetTransform(f"{path}/{axis}", RigidTransform(R, R @ [0.0, 0.0, TRIAD_LENGTH / 2]))

    def _set_colour(self, path: str, colour: Rgba, t: float) -> None:
        """The colour of the object at `path`: live when it changes, and keyed in a recording at every call."""
        rgba = _rgba_list(colour)
        last = self._colours.get(path)
        if last is None or max(abs(a - b) for a, b in zip(last, rgba)) > 0.01:
            self._meshcat.SetProperty(path, "color", rgba)
            self._colours[path] = rgba
        if id(self._meshcat) in _RECORDING:
            recording = self._meshcat.get_mutable_recording()
            recording.SetProperty(recording.frame(t), f"{path}/<object>", "material.color", rgba[:3])

    def _set_visible(self, path: str, visible: bool, t: Optional[float]) -> None:
        self._visible[path] = visible
        self._meshcat.SetProperty(path, "visible", visible, t)

    def _Publish(self, context):
        if not self._initialized:  # a ForcedPublish without the simulator's initialization
            self._Initialize(context)
        m = self._meshcat
        t = context.get_time()
        if not self._opened:
            # The visualizer has added the reader's geometry by now (its initialization ran): see into the slot.
            for path in READER_VISUALS:
                m.SetProperty(path, "modulated_opacity", READER_OPACITY)
            self._opened = True
        if self._scripted is not None and not self._timeline:
            self._new_move(t, None, self._scripted[1], self._scripted[0])
        if self._with_buttons:
            poll_view_buttons(m, self._X_WR, self._clicks)
        poses = self._poses.Eval(context)
        if self._command.HasValue(context):
            # A move begins when the sequencer commands it (the move source starts it on its next 2 ms step, and
            # the detector's latch clears there): the sequencer decides on the same 20 ms grid as this publishes.
            command = self._command.Eval(context)
            if command[0] > 0 and command[0] != self._move_id:
                self._move_id = command[0]
                self._new_move(t, int(command[0]), command[3:], None)
        latched = self._constrained.HasValue(context) and self._constrained.Eval(context)[0] > 0.5
        if self._detection_time.HasValue(context):
            fired_at = float(self._detection_time.Eval(context)[0])
            if np.isfinite(fired_at) and fired_at != self._fired_at:
                self._detector_fired(fired_at, t, poses)
            self._fired_at = fired_at
        if self._reader.HasValue(context):
            attempts = self._reader.Eval(context).attempts
            if len(attempts) > self._n_attempts:
                self._n_attempts = len(attempts)
                self._verdict(t, attempts[-1])
        R_top = poses[self._top_index].rotation().matrix()
        for path, index, X_B_skin in self._skins:
            X_WB = poses[index]
            m.SetTransform(path, X_WB @ X_B_skin, t)
            colour = DETECTOR_RED if latched else bend_colour(
                _rotation_angle(R_top.T @ X_WB.rotation().matrix()), self._max_bend)
            self._set_colour(path, colour, t)
        for path, index, X_B_track in self._tracks:
            m.SetTransform(path, poses[index] @ X_B_track, t)
        if id(m) in _RECORDING:
            # Visibility tracks of a recording are keyed every frame: a key only at changes would be missing for
            # the frames before the recording's first change (live, each change was sent when it happened).
            for path, visible in self._visible.items():
                m.SetProperty(path, "visible", visible, t)

    def _new_move(self, t: float, move_id: Optional[int], q_destination, name: Optional[str]) -> None:
        entry = dict(t=float(t), move_id=move_id)
        move = self._planner.pending_move if self._planner is not None else None
        if move is not None:
            entry.update(move_index=move.move_index, phase=move.phase, kind=move.kind,
                         attempt=move.attempt_index,
                         label=f"move {move.move_index}: {'return from ' if move.is_return else ''}{move.phase}"
                               f"{'' if move.is_return else f' (attempt {move.attempt_index + 1})'}")
        else:
            entry.update(label=name or f"move {move_id}")
        self._timeline.append(entry)
        self._show_label("move_label", f"move_{len(self._timeline) - 1}", entry["label"], Rgba(0.15, 0.2, 0.35, 1), t)
        # A new move clears the detector's marker (its latch clears too); a new attempt clears the last verdict.
        self._set_visible(f"{INSPECT_PREFIX}/detector/marker", False, t)
        for path in [p for p in self._visible if p.startswith(f"{INSPECT_PREFIX}/detector_label/")]:
            self._set_visible(path, False, t)
        if move is None or not move.is_return:
            self._show_verdict(None, t)
        self._plant.SetPositions(self._scratch, self._wam, np.asarray(q_destination, dtype=float))
        self._meshcat.SetTransform(f"{INSPECT_PREFIX}/destination",
                                   self._edge_frame.CalcPoseInWorld(self._scratch), t)
        self._set_visible(f"{INSPECT_PREFIX}/destination", True, t)

    def _edge_point(self, poses) -> np.ndarray:
        seg = self._edge_segment
        return poses[seg.body_index] @ (-np.array(seg.p_CBo))

    def _detector_fired(self, fired_at: float, t: float, poses) -> None:
        """The detector latched at `fired_at`; the marker goes where the card's bottom edge is now (t, at most
        one publish period later)."""
        p_W = self._edge_point(poses)
        self._firings.append(dict(t=float(fired_at), move=self._timeline[-1]["label"] if self._timeline else None,
                                  edge_W=[float(v) for v in p_W]))
        # Oriented like R, so the pin stands out of the slot (z_R).
        self._meshcat.SetTransform(f"{INSPECT_PREFIX}/detector/marker", RigidTransform(self._X_WR.rotation(), p_W), t)
        self._set_visible(f"{INSPECT_PREFIX}/detector/marker", True, t)
        self._show_label("detector_label", f"fired_{len(self._firings)}", f"detector fired at {fired_at:.3f} s",
                         DETECTOR_RED, t)

    def _verdict(self, t: float, attempt) -> None:
        label = "read" if attempt.read else str(attempt.reason)
        self._verdicts.append(dict(t=float(t), verdict=label, slide=attempt.slide,
                                   speed_mean_m_s=float(attempt.speed_mean)))
        self._show_verdict(label, t)

    def _show_verdict(self, label: Optional[str], t: float) -> None:
        """The head window and a label object named by the verdict (read, or the failure's reason)."""
        m = self._meshcat
        colour = HEAD_IDLE if label is None else READ_GREEN if label == "read" else FAILED_RED
        self._set_colour(f"{INSPECT_PREFIX}/head_window", colour, t)
        text = "reader: no verdict yet" if label is None else f"reader: {label}"
        self._show_label("reader_verdict", "none" if label is None else _safe_name(label), text,
                         Rgba(0.45, 0.35, 0.05, 1.0) if label is None else colour, t)

    def _show_label(self, group: str, name: str, text: str, background: Rgba, t: float) -> None:
        """Shows the text label `name` of `group` (creating it the first time) and hides the group's others."""
        path = f"{INSPECT_PREFIX}/{group}/{name}"
        if path not in self._visible:
            self._meshcat.SetObject(path, text_label_mesh(text, Rgba(background.r(), background.g(),
                                                                     background.b(), 1.0)), Rgba(1, 1, 1, 1))
            if id(self._meshcat) in _RECORDING:
                # A replay holds every object from its start: hidden until now (a visibility track holds its
                # first key's value before it, so the key at frame 0 is needed).
                self._meshcat.get_mutable_recording().SetProperty(0, path, "visible", False)
        for other in [p for p in self._visible if p.startswith(f"{INSPECT_PREFIX}/{group}/")]:
            if other != path and self._visible[other]:
                self._set_visible(other, False, t)
        self._set_visible(path, True, t)

    # --- the replay's label ----------------------------------------------------------------------
    def summary(self) -> dict:
        """The trial as the replay's label shows it: info, outcome, moves with their start times."""
        result = self._planner.result if self._planner is not None else None
        info = dict(self._trial_info)
        if result is not None:
            info.update(outcome="success" if result.success else result.reason, moves=result.n_moves,
                        detector_firings=result.detector_firings)
        elif self._scripted is not None:  # a scripted run: its name and what the reader said last
            info.update(run=self._scripted[0], reader=self._verdicts[-1]["verdict"] if self._verdicts else "none",
                        detector_firings=len(self._firings))
        return dict(trial=info, timeline=self.timeline, firings=self.firings, verdicts=self.verdicts,
                    views={v: [three_js_position(p) for p in view_pose(self._X_WR, v)] for v in VIEWS})

    def decorate_replay(self, page: str) -> str:
        """The StaticHtml() page with the trial's label (see the module docstring) added before </body>."""
        return add_replay_label(page, self.summary())


_LABEL_HTML = """
<div id="cardswipe-label" style="position:absolute;left:8px;top:8px;z-index:10;max-width:40%;
 font:12px/1.35 monospace;color:#111;background:rgba(255,255,255,0.85);padding:6px 8px;border-radius:4px">
 <div id="cardswipe-title" style="font-weight:bold"></div>
 <div id="cardswipe-now"></div>
 <div><button id="cardswipe-view-reader">Reader view</button> <button id="cardswipe-view-slot">Slot view</button></div>
 <details open><summary>move boundaries (click to seek)</summary><ol id="cardswipe-moves" start="0"
  style="margin:2px 0;padding-left:20px"></ol></details>
</div>
<script>
(() => {
  const data = __DATA__;
  // The animation's own clock (the Animations panel's "time" is updated only while it plays).
  const now = () => (viewer.animator && viewer.animator.actions.length) ? viewer.animator.actions[0].time : 0;
  const seek = (t) => { viewer.animator.pause(); viewer.animator.seek(t); viewer.animator.display_progress(t); };
  window.cardswipe = {data, seek, now};
  const esc = (s) => String(s).replace(/[&<>"]/g, (c) => ({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;"}[c]));
  const info = Object.entries(data.trial).map(([k, v]) => `${k} ${v}`).join(" · ");
  document.getElementById("cardswipe-title").innerHTML = esc(info || "cardswipe replay");
  const list = document.getElementById("cardswipe-moves");
  data.timeline.forEach((m, i) => {
    const li = document.createElement("li");
    const a = document.createElement("a");
    a.href = "#"; a.textContent = `${m.t.toFixed(2)} s  ${m.label}`;
    a.onclick = (e) => { e.preventDefault(); seek(m.t); };
    li.appendChild(a); list.appendChild(li);
  });
  const setView = (name) => {
    const [camera, target] = data.views[name];
    viewer.set_property(["Cameras", "default", "rotated", "<object>"], "position", camera);
    viewer.set_camera_target(target);
    viewer.set_dirty();
  };
  document.getElementById("cardswipe-view-reader").onclick = () => setView("reader");
  document.getElementById("cardswipe-view-slot").onclick = () => setView("slot");
  const last = (items, t) => items.filter((x) => x.t <= t + 1e-6).pop();
  const tick = () => {
    const t = now();
    const move = last(data.timeline, t), verdict = last(data.verdicts, t), fired = last(data.firings, t);
    const parts = [`t ${t.toFixed(2)} s`, move ? move.label : "start"];
    if (fired && (!move || fired.t >= move.t)) parts.push("DETECTOR FIRED");
    if (verdict && (!move || verdict.t >= move.t - 1e-6)) parts.push(`reader: ${verdict.verdict}`);
    document.getElementById("cardswipe-now").textContent = parts.join(" · ");
    Array.from(list.children).forEach((li, i) => {
      li.style.fontWeight = (move && data.timeline[i] === move) ? "bold" : "normal";
    });
    document.title = `${info ? info + " | " : ""}${parts.join(" · ")}`;
  };
  setInterval(tick, 100);
  tick();
})();
</script>
"""


def add_replay_label(page: str, summary: dict) -> str:
    """Adds the trial label and its scripts to a Meshcat StaticHtml() page (see TrialInspector.summary)."""
    data = json.dumps(summary).replace("</", "<\\/")  # no early end of the <script> element
    block = _LABEL_HTML.replace("__DATA__", data)
    head, sep, tail = page.rpartition("</body>")
    return head + block + sep + tail if sep else page + block
