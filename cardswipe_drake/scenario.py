"""The Scenario: every physical and experimental parameter of a run, as one dataclass tree.

Why one module of about 540 lines: the tree is the single source of parameters and `cardswipe scenario keys`
reads the fields' comments from its source; its loading and checks are the other half (the ranges themselves are
scenario_fields.py).

Loaded from YAML with pydrake's `yaml_load_typed` (Drake's convention, as in examples/hardware_sim):
the packaged default_scenario.yaml first, then an optional user file on top of it, then `--set key=value`
overrides on top of that. Every value is then range-checked, so a bad file fails here with the field's name
and the allowed range instead of deep inside Drake.
"""



import dataclasses as dc
import importlib.resources
import math
import re
from pathlib import Path
from typing import List, Optional

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig

from cardswipe_drake.scenario_fields import (FIELD_SPECS, TASK_SECTIONS, FieldError, check_fields, check_value,
                                             describe_keys, is_section, section_field_names)
from cardswipe_drake.world.key_lock_config import KeyLockConfig, KeyLockConfigError, check_key_lock_yaml
from cardswipe_drake.world.key_lock_config import validate as validate_key_lock

CARD_THICKNESS_ISO = 0.76e-3
# m of the sprung head's body behind its face (world/workcell.py models that much of it; the rest of a real head,
# its can and pins, lies farther back in the wall and touches nothing).
HEAD_BODY_DEPTH = 1.0e-3
# ISO/IEC 7811: track 2's centre line 5.664 + 1.5 * 2.794 mm above the card's bottom edge; the head sits there.
ISO_TRACK2_HEIGHT = 9.855e-3


class ScenarioError(ValueError):
    """A scenario file, override or value is invalid; the message names the field."""


@dc.dataclass
class CardConfig:
    """ISO 7810 ID-1 PVC card as a tree of rigid segments joined by beam-theory hinges (see card.py)."""

    length: float = 85.60e-3  # m, along the slot (x_C)
    height: float = 53.98e-3  # m, bottom edge to grasped edge (z_C)
    thickness: float = CARD_THICKNESS_ISO  # m
    # m: the radius of the two bottom corners (the ones that enter the slot) in the card's plane, in the collision
    # and visual geometry; ISO/IEC 7810 ID-1 gives 3.18e-3. 0 (square) by default: the rounded corner's compliant
    # Convex piece is 10-17x softer edge-on than the card's boxes (measured face-on and edge-on against a box), and
    # with it a card aimed 1.2-1.5 mm off the gap overlaps a lead-in wall by 0.94-1.9 mm, more than its thickness
    # (tests/test_reader_physics.py, measured at c746dda). --set card.corner_radius=3.18e-3 for the ISO corners.
    corner_radius: float = 0.0
    density: float = 1350.0  # kg/m^3, rigid PVC
    youngs_modulus: float = 2.7e9  # Pa, rigid PVC (2.4-3.3 GPa)
    # The fingers and Velcro hold the top band of the card rigidly; the card bends below it.
    grip_band: float = 14.0e-3  # m of card height inside the grasp
    # Free height below the grasp split into elements; each hinge sits at its element's centre (k = E I / l).
    # The element lengths are chosen so that the bottom element holds the whole magnetic stripe.
    height_element_lengths: List[float] = dc.field(default_factory=lambda: [12.0e-3, 27.98e-3])
    # The bottom strip (the part in the slot) bends along the card's length too: elements per half-length.
    length_elements_per_side: int = 2
    # Reflected inertia added on each hinge (kg m^2): regularises the ~0.3 g flaps under stiff contact
    # without changing the static stiffness.
    hinge_rotor_inertia: float = 2.0e-7
    # Damping of each hinge as a fraction of its stiffness (N m s/rad per N m/rad).
    hinge_damping_time: float = 2.0e-3
    # Pa (0 = rigid). Measured (studies/fidelity/contact_sweep.py): face-on contact of the ~1 g strips kicks them off a
    # wall in one 2 ms step above ~2e6 Pa; 1e6 with stiff walls is stable and does not tunnel.
    hydroelastic_modulus: float = 1.0e6
    hunt_crossley_dissipation: float = 5.0  # s/m
    relaxation_time: float = 0.01  # s (SAP)
    # PVC on a polished head and smooth slot. Measured: at 0.35 the light segments fall into a 6 ms stick-slip
    # limit cycle against the wall that lifts the stripe 0.5 mm off the head; 0.2 rubs smoothly.
    friction: float = 0.2
    held_flipped: bool = False  # True: the stripe faces away from the head (the wrong orientation)
    track_data: str = ";1234567890123456=30121010000000000000?"


@dc.dataclass
class ReaderConfig:
    """The swipe reader on its fixture board. Frame R: origin at the slot floor centre, x_R up the slot,
    z_R out of the slot toward the robot (see docs/simulation.md, Geometry)."""

    present: bool = True  # False: calibration in mid-air (the reader's collision geometry is removed)
    slot_floor_position: List[float] = dc.field(default_factory=lambda: [0.80, 0.0, 0.60])  # m, world
    yaw_deg: float = 0.0  # rotation of the fixture about world z
    body_length: float = 0.090  # m, along the slot
    body_width: float = 0.026  # m, across the slot
    body_height: float = 0.027  # m, from the board to the top face
    gap: float = 1.2e-3  # m, slot width; must exceed the card's thickness
    depth: float = 0.018  # m, slot floor to top face
    # The slot walls are straight and parallel only near the head (ID TECH SecureHead SPI manual, head mounting
    # item 8: "about 10 mm on each side of the magnetic head's crown"); beyond that the slot widens.
    straight_half_length: float = 10.0e-3  # m either side of the head's crown (x_R = 0)
    # Slot width at the end faces: the lead-in and lead-out are wider with "gradual transition with no edges" (same
    # item); each wall's face runs straight from the straight part to the end face. ASSUMPTION: no vendor drawing
    # with numbers was found; 4 mm (3.3x the gap) is a moulded funnel that catches a card whose mid-plane is up to
    # (4 - 0.76) / 2 = 1.6 mm off the gap's centre, and widens the 12.4 mm walls by 1.4 mm each over 35 mm (a
    # 2.3 degree slope, no edge a card could catch on). Equal to gap: the square slot of earlier sessions.
    lead_in_gap: float = 4.0e-3  # m
    head_wall: int = 1  # the head sits in the wall at y_R = head_wall * gap / 2
    head_height: float = ISO_TRACK2_HEIGHT  # m above the slot floor: track 2 of a seated card
    head_window: float = 1.4e-3  # m, half-height of the head's active window
    # The sprung head (ID TECH SecureHead SPI manual, head mounting items 10-12): its own body on a slide across
    # the gap, pushed toward the card by a slightly preloaded spring against a stop, with free space behind it.
    # 0 m of travel: the head is part of the wall, flush with it (the rigid head of earlier sessions).
    head_travel: float = 1.25e-3  # m behind the head: "a minimum of 1.25~1.52 mm space behind the head" (item 10)
    # N at the stop. ASSUMPTION: "slightly preloaded" (item 11) gives no number; 0.3 N (about 30 gf) is a light
    # touch, small beside the newtons a hand or the arm pushes a card with.
    head_preload: float = 0.3
    # N/m. ASSUMPTION (no source found): 200 N/m adds 0.25 N over the full 1.25 mm, so the head presses the
    # stripe with 0.3-0.55 N wherever the card puts it; explicit in SAP, so sqrt(k/m) * time_step must stay < 2
    # (0.52 at 3 g and 2 ms).
    head_stiffness: float = 200.0
    head_mass: float = 3.0e-3  # kg. ASSUMPTION: a small three-track read head's core and can, a few grams
    head_length: float = 6.0e-3  # m of head face along the slot (x_R). ASSUMPTION: a typical head's face
    # m of head face across the tracks (z_R). ASSUMPTION: three ISO tracks, 3 x 2.794 mm, centred on head_height.
    head_face_height: float = 8.4e-3
    # m that the crown stands proud of the wall at rest, so the stripe presses it back. ASSUMPTION: 0.1 mm leaves
    # the card 0.34 of the slot's 0.44 mm of play; it must stay below (gap - card.thickness) / 2.
    head_protrusion: float = 0.1e-3
    max_stripe_gap: float = 0.35e-3  # m, stripe farther than this from the head loses the signal
    speed_min: float = 0.076  # m/s (3 in/s, ID TECH MiniMag)
    speed_max: float = 1.52  # m/s (60 in/s)
    stop_time: float = 0.02  # s without motion in mid-pass counts as stopped
    # The read model's own thresholds (reader/stripe.py ReaderSpec says why each has its value).
    stop_speed: float = 0.02  # m/s: below this windowed speed the stripe stands still (a quarter of speed_min)
    speed_window: float = 0.01  # s: the speed is the distance travelled over this window (5 samples at 500 Hz)
    reverse_distance: float = 0.5e-3  # m back from the farthest point reached is a reversal (~1.5 bits of track 2)
    start_travel: float = 1.0e-3  # m into the encoded region before a pass counts as started (> reverse_distance)
    friction: float = 0.2
    # Hydroelastic modulus of the reader's walls, base and the board (Pa); 0 makes them rigid hydroelastic.
    hydroelastic_modulus: float = 3.0e8
    # Which parts get no hydroelastic properties, so that the compliant card's contact with them falls back to
    # point contact (under plant.contact_model=hydroelastic_with_fallback): "none", or "away_from_head" (the slot
    # floor's base, the wall opposite the head and the board; the head's wall stays hydroelastic). A speed
    # option (scenarios/fast-point-walls.yaml, docs/fast_contact.md), never the default.
    point_contact: str = "none"


@dc.dataclass
class ComputedTorqueGains:
    """The computed-torque controller's gains per joint (controller.kind = computed_torque; scenarios/
    computed-torque.yaml). They are ACCELERATION gains (the controller multiplies them by M(q)), so the light wrist
    needs far larger values than the shoulder for a similar torque stiffness: critically damped (kd = 2 sqrt(kp))."""

    # 1/s^2. Measured at the experiments' poses (studies/fidelity/controller_stiffness.py, docs/controller.md): 0.7-1.6x
    # the stiffness of libbarrett's wam7 joint PID at J1-J4 (M(q) kp against kp), 2-3x at the wrist
    kp: List[float] = dc.field(default_factory=lambda: [2500.0, 2500.0, 2500.0, 2500.0, 1.0e4, 1.0e4, 1.0e4])
    kd: List[float] = dc.field(default_factory=lambda: [100.0, 100.0, 100.0, 100.0, 200.0, 200.0, 200.0])  # 1/s
    # 1/s^3. Nonzero: Drake's InverseDynamicsController with its continuous integral (the diagram is no longer discrete).
    ki: List[float] = dc.field(default_factory=lambda: [0.0] * 7)


@dc.dataclass
class ControllerConfig:
    """The WAM's joint controller (station/controller.py). `barrett_pid` is what a real WAM runs: libbarrett's
    joint-space PID on the position error plus gravity compensation, with the gains of libbarrett config/wam7w.conf
    block `joint_position_control` (BarrettTechnology/libbarrett @ 109faf60; reference wam-parameters.md section 7).
    These are TORQUE gains, J1..J7."""

    # "barrett_pid" (libbarrett's PID + gravity compensation, no inverse-dynamics feed-forward) or
    # "computed_torque" (PD acceleration gains through InverseDynamics, the station's controller before the PID)
    # The default stays the stiff computed-torque arm: at libbarrett's gains the experiments cannot run (measured,
    # docs/fidelity.md "Barrett's PID as the default"): the moves must take twice as long or J2 clamps at 20 N m,
    # and even then 13 of 120 random Exp. 2 sequences ended in a straight path the planner could not start from
    # where the compliant arm was, and 7 damaged the card with the detector on. The PID: scenarios/barrett-pid.yaml.
    kind: str = "computed_torque"
    # N m/rad, wam7w.conf joint_position_control kp
    kp: List[float] = dc.field(default_factory=lambda: [900.0, 2500.0, 600.0, 500.0, 50.0, 50.0, 8.0])
    # N m/(rad s), wam7w.conf ki. Kept: libbarrett integrates ki T_s e every cycle (pid_controller-inl.h line 156);
    # the file sets no integrator_limit, so the integral is unbounded there too (line 157 skips the clamp)
    ki: List[float] = dc.field(default_factory=lambda: [2.5, 5.0, 2.0, 0.5, 0.5, 0.5, 0.1])
    # N m s/rad, wam7w.conf kd, on the backward difference of the position error (pid_controller-inl.h line 163)
    kd: List[float] = dc.field(default_factory=lambda: [10.0, 20.0, 5.0, 2.0, 0.5, 0.5, 0.05])
    # N m, wam7w.conf control_signal_limit: the PID's output clamp; gravity compensation is added after it
    control_signal_limit: List[float] = dc.field(default_factory=lambda: [25.0, 20.0, 15.0, 15.0, 5.0, 5.0, 5.0])
    computed_torque: ComputedTorqueGains = dc.field(default_factory=ComputedTorqueGains)


# The motors' viscous friction reflected to the joints (N m s/rad): b_joint = J^T diag(b_motor) J, J = libbarrett's
# j2mp (wam7w.conf; wam-parameters.md 4.3), b_motor = Barrett wiki MotorsMaterialsPower viscous friction 7.549e-5
# (M1-4), 8.899e-6 (M5-6), 1.259e-6 (M7) N m/rpm x 60/(2 pi). The coupled J2/J3 and J5/J6 products are diagonal
# (their two motors have equal friction and the off-diagonal terms cancel: 28.25 x 16.8155 b - 28.25 x 16.8155 b).
# J1 42^2 b1, J2 2 x 28.25^2 b2, J3 2 x 16.8155^2 b2, J4 18^2 b4, J5 = J6 2 x 9.7^2 b5, J7 14.93^2 b7.
MOTOR_JOINT_DAMPING = [1.272, 1.151, 0.4077, 0.2336, 0.01599, 0.01599, 0.002680]


@dc.dataclass
class RobotConfig:
    """The simulated WAM's own physics beyond its SDF (not the controller's model: the control plant keeps none)."""

    # N m s/rad per joint J1..J7, applied as the plant's joint damping: the motors' viscous friction reflected
    # through the cable drives (scenario.MOTOR_JOINT_DAMPING says how). All zeros: the undamped arm of earlier runs.
    joint_damping: List[float] = dc.field(default_factory=lambda: list(MOTOR_JOINT_DAMPING))


@dc.dataclass
class SensingConfig:
    torque_noise_std: float = 0.02  # N m, Gaussian, per joint per 2 ms sample
    # The expected-torque model (inverse dynamics of the control model, station/sensing.py; the residual signal is
    # the measured torque minus it) includes the plant's joint friction, robot.joint_damping (the motors' viscous
    # friction, wam-parameters.md §4.3): the same numbers as the arm's, so that the residual is what the plan's
    # free-space motion does not explain. false: the model without friction of the first issue-20 runs, whose
    # residual carried B·q̇ in free space (J2: 0.89 N m at most in mid-air calibration, against 0.31 N m with the
    # friction off; docs/fidelity.md §4). Set in 2026-12-19's session after that measurement, before the runs on it.
    expected_model_friction: bool = True


@dc.dataclass
class DamageConfig:
    """The human experimenter of the paper: stops a trial that bends the card too far."""

    max_bend_deg: float = 25.0
    forced_out_bend_deg: float = 5.0  # an edge out of the gap with at least this bend was forced out


@dc.dataclass
class DetectorConfig:
    """The background model (paper §IV): discretisation sensitivity and components."""

    # 1/N m: cell size 1/delta in PCA coordinates (the paper: 1/4). The largest of compare_detectors' grid whose
    # well-aimed sequencer slide stays below 0.4 of a cell (0.5 leaves S = {0}) at all nine reader poses of
    # studies/reader-poses.yaml, calibrated at each: 0.23-0.38 (studies/detector/margin_cause.py; 0.9 would give up to
    # 0.46); it detects all 11 wall cases before the card is forced out (docs/results/detectors_faces.md).
    delta: float = 0.75
    components: int = 7
    signal: str = "residual"  # the paper's raw joint torque; "residual" = measured - expected


@dc.dataclass
class MoveDurations:
    """Duration of each phase's one movement (s). The paper gives none. The slide's ~0.1 m at a mean of 0.25 m/s
    is mid-range for a swipe reader (7.6-152 cm/s). Barrett's PID cannot follow these: at them libbarrett's clamp
    holds J2 at 20 N m and the arm falls 0.24 rad behind a calibration move (studies/fidelity/move_duration_check.py);
    scenarios/barrett-pid.yaml doubles them (docs/fidelity.md, "Move durations")."""

    start: float = 0.7  # to the start point, 10-15 cm out, in mid-air
    insert: float = 0.5
    slide: float = 0.4
    # A return to where a failed phase started (not stoppable: it retraces the way it came). Calibration swipes
    # include returns; at 0.35 s their torques turned the background model's components so that a well-aimed
    # swipe was flagged (measured, n = 8000), which 0.5 s does not.
    back: float = 0.5


@dc.dataclass
class SequencerConfig:
    move_duration: MoveDurations = dc.field(default_factory=MoveDurations)
    candidates: int = 1000  # destinations scored per decision (the paper: 1000; k = 3, learner.N_NEIGHBORS)
    # Bound on phase moves per sequence (returns not counted), so no condition can loop forever; 12 leaves
    # room for rule (2)'s ten failures in a row plus another attempt. Each constrained attempt costs about a
    # second of simulation (the move, the stop, the settle, the return), so the bound sets the run time.
    # ASSUMED: the paper names no bound ("each phase can be attempted many times during a sequence"; a sequence
    # ends when a slide completes, read or not). A sequence that reaches it ends unread (reason "bound"), so on
    # regions where most moves are stopped the bound, not the reader, can decide the rate:
    # studies/move-bound.yaml varies it.
    max_moves: int = 12
    consecutive_next_failures: int = 10  # rule (2): the next phase constrained this many times in a row


@dc.dataclass
class AnchorsConfig:
    """Where the twelve anchor points of Fig. 5 sit relative to the reader (m; anchors.py has the sketch and the
    reasons). Heights are of the card's bottom edge above the slot floor (negative: into the floor)."""

    start_distance: float = 0.125  # the start rectangle, out from the board (the paper: 10-15 cm)
    start_length: float = 0.090  # its extent along the slot: the reader's face
    start_width: float = 0.026  # and across it
    end_offset: float = 0.010  # the card's centre beyond the entry (insert) and exit (slide) end
    # Insert and slide: the paper's "about 1 cm away from the four corners of the two opposite sides of the card
    # reader". The default reader's end face is 26 mm across (body_width) and 27 mm high, from the board
    # (depth - body_height = -9 mm) to the top face (depth = 18 mm), so each region spans that face. The narrow
    # reading of earlier sessions (the edge within 1.5-2 mm of the gap) is scenarios/narrow-anchors.yaml.
    insert_half_width: float = 13.0e-3  # the insert rectangle spans y_R in [-w, +w]
    insert_z_low: float = -9.0e-3
    insert_z_high: float = 18.0e-3
    slide_half_width: float = 13.0e-3
    slide_z_low: float = -9.0e-3
    slide_z_high: float = 18.0e-3


class AnchorError(ValueError):
    """Bad anchor input (direction, geometry); the message names the field."""


def check_geometry(g: "AnchorsConfig") -> "AnchorsConfig":
    """Raises AnchorError naming the first field of `g` that is out of range; returns g."""
    if not isinstance(g, AnchorsConfig):
        raise AnchorError(f"geometry: expected a scenario.AnchorsConfig, got {type(g).__name__}")
    for field in dc.fields(g):
        value = getattr(g, field.name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise AnchorError(f"anchors.{field.name} = {value!r}: expected a finite number (m)")
    for name in ("start_distance", "start_length", "start_width", "insert_half_width", "slide_half_width"):
        if getattr(g, name) <= 0:
            raise AnchorError(f"anchors.{name} = {getattr(g, name)!r}: expected > 0 m")
    if g.end_offset < 0:
        raise AnchorError(f"anchors.end_offset = {g.end_offset!r}: expected >= 0 m (beyond the end)")
    for phase in ("insert", "slide"):
        low, high = getattr(g, f"{phase}_z_low"), getattr(g, f"{phase}_z_high")
        if low >= high:
            raise AnchorError(f"anchors.{phase}_z_low = {low!r}: expected < {phase}_z_high = {high!r}")
    return g



# s, the WAM's 500 Hz: the default plant step (ReaderSpec's default period too).
DEFAULT_TIME_STEP = 0.002


def default_plant_config() -> MultibodyPlantConfig:
    """The plant of the paper's setup: a 2 ms step (the WAM's 500 Hz), SAP, hydroelastic contact with point-contact
    fallback. Fields not set here keep Drake's defaults (MultibodyPlantConfig's own), as the station always had."""
    return MultibodyPlantConfig(time_step=DEFAULT_TIME_STEP, discrete_contact_approximation="sap",
                                contact_model="hydroelastic_with_fallback", sap_near_rigid_threshold=1.0)


# What each plant field means here (`cardswipe scenario keys`); Drake's MultibodyPlantConfig documents the rest.
PLANT_COMMENTS = {
    "time_step": "s, the WAM's 500 Hz; every 500 Hz system of the station (sensing, loggers, detector) uses it",
    "use_sampled_output_ports": "the plant's output ports report the last step's sample (Drake's default) or are "
                                "computed from the current state",
    "penetration_allowance": "m, sets the stiffness of point contact where no hydroelastic properties are given",
    "stiction_tolerance": "m/s, TAMSI's regularisation (SAP does not read it)",
    "contact_model": "hydroelastic_with_fallback (the default), hydroelastic, or point",
    "discrete_contact_approximation": "sap (the default), similar or lagged",
    "sap_near_rigid_threshold": "SAP regularises contacts stiffer than this (in units of the step's near-rigid "
                                "limit; Drake's default 1)",
    "contact_surface_representation": "polygon (Drake's default) or triangle",
    "adjacent_bodies_collision_filters": "bodies joined by a joint do not collide (Drake's default)",
}

# The top-level keys that the `plant:` section replaced; old scenario files and `--set` overrides still use them.
LEGACY_PLANT_KEYS = ("time_step", "discrete_contact_approximation", "contact_model", "sap_near_rigid_threshold")


@dc.dataclass
class StationConfig:
    """Which systems the station holds beside the plant, the controller and the sensing (as Drake's hardware_sim
    scenario lists its drivers). The detector joins when a background model is given to build_station."""

    oracle: bool = True  # the task's success oracle (the card reader)
    sequencer: bool = False  # the k-NN sequencer drives the moves (otherwise the diagram's move_command input)
    # Contact statistics: only observers read them, and the monitor's Python loop over the contact surfaces
    # costs about an eighth of a step (benchmarks/bench_trial.py), so the experiment runner leaves it out.
    contact_monitor: bool = True
    contact_visualization: bool = True  # contact forces in Meshcat (with a Meshcat only)
    inspection: bool = True  # the TrialInspector's camera and overlays in Meshcat (with a Meshcat only)
    view: str = "reader"  # the inspector's camera: "reader" or "slot"


@dc.dataclass(eq=False)
class Scenario:
    # The task (tasks/__init__.py TASKS, `cardswipe tasks`); each task owns its sections (card-swipe: card,
    # reader, anchors, damage).
    task: str = "card-swipe"
    # Drake's own plant settings, as in Drake's examples/hardware_sim scenarios.
    plant: MultibodyPlantConfig = dc.field(default_factory=default_plant_config)
    seed: int = 0
    card: CardConfig = dc.field(default_factory=CardConfig)
    reader: ReaderConfig = dc.field(default_factory=ReaderConfig)
    robot: RobotConfig = dc.field(default_factory=RobotConfig)
    controller: ControllerConfig = dc.field(default_factory=ControllerConfig)
    sensing: SensingConfig = dc.field(default_factory=SensingConfig)
    damage: DamageConfig = dc.field(default_factory=DamageConfig)
    detector: DetectorConfig = dc.field(default_factory=DetectorConfig)
    sequencer: SequencerConfig = dc.field(default_factory=SequencerConfig)
    anchors: AnchorsConfig = dc.field(default_factory=AnchorsConfig)
    station: StationConfig = dc.field(default_factory=StationConfig)
    # The key-lock task's own tree (world/key_lock_config.py; scenarios/key-lock.yaml): None for the card task, so
    # a card scenario's YAML (and every run stored from one) is what it was before the key-lock task existed.
    key_lock: Optional[KeyLockConfig] = None

    @property
    def time_step(self) -> float:
        """s, the plant's step: the period of every 500 Hz system of the station."""
        return self.plant.time_step

    def __eq__(self, other) -> bool:
        # Drake's MultibodyPlantConfig compares by identity: two scenarios are equal when they say the same.
        return isinstance(other, Scenario) and scenario_to_yaml(self) == scenario_to_yaml(other)


# The classes whose source holds the fields' comments (`cardswipe scenario keys`).
_SECTION_CLASSES = (Scenario, CardConfig, ReaderConfig, RobotConfig, ControllerConfig, ComputedTorqueGains,
                    SensingConfig, DamageConfig, DetectorConfig, MoveDurations, SequencerConfig, AnchorsConfig,
                    StationConfig)


def with_station(scenario: Scenario, **settings) -> Scenario:
    """A copy of `scenario` whose `station` section has `settings` changed (e.g. sequencer=True)."""
    return dc.replace(scenario, station=dc.replace(scenario.station, **settings))


def packaged_scenario_path(name: str) -> Path:
    """A scenario file shipped in the package (e.g. key_lock_scenario.yaml, the key-lock task's)."""
    return Path(str(importlib.resources.files("cardswipe_drake") / name))


def default_scenario_path() -> Path:
    return Path(str(importlib.resources.files("cardswipe_drake") / "default_scenario.yaml"))


def load_scenario(path: Optional[str | Path] = None, overrides: Optional[List[str]] = None) -> Scenario:
    """The default scenario, then `path` on top, then each "dotted.key=value" override; validated.
    An empty file (or one of comments only) changes nothing."""
    scenario = _load_document(default_scenario_path(), Scenario(), "default")
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise ScenarioError(f"scenario file {path}: no such file")
        scenario = _load_document(path, scenario, f"file {path}")
    for override in overrides or []:
        scenario = apply_override(scenario, override)
    validate(scenario)
    return scenario


def scenario_from_yaml(text: str, where: str = "YAML text") -> Scenario:
    """A whole scenario from YAML text (what scenario_to_yaml wrote: a run's stored scenario, a worker's copy),
    through the same checks as load_scenario: known keys, kinds, ranges, then validate."""
    data = _parse_yaml(text, where)
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario {where}: the top level is {_plain_kind(data)}; expected a mapping of "
                            "scenario keys")
    if any(key in data for key in LEGACY_PLANT_KEYS):  # written before the plant section (a run's stored text)
        data = _moved_into_plant(data, where)
        text = yaml.safe_dump(data)
    if _stored_before_barrett_pid(data):
        data = _as_stored_before_barrett_pid(data)
        text = yaml.safe_dump(data)
    _check_tree(data, Scenario(), "", where)
    scenario = _load_yaml(Scenario, data=text, defaults=Scenario(), where=where)
    validate(scenario)
    return scenario


def apply_override(scenario: Scenario, override: str) -> Scenario:
    """Applies one "a.b.c=value" override (value in YAML syntax, e.g. reader.gap=0.0015)."""
    key, sep, value = override.partition("=")
    if not sep or not key.strip():
        raise ScenarioError(f"override {override!r}: expected key=value, e.g. reader.gap=0.0015")
    parts = key.strip().split(".")
    if parts[0] in LEGACY_PLANT_KEYS:
        parts = ["plant"] + parts  # an old top-level plant key: it lives in the plant section now
    _check_key_path(parts)
    where = f"--set {override}"
    if len(parts) == 1 and parts[0] in TASK_SECTIONS:
        # As for any other section: a whole task section is not one value (a scenario file can hold it).
        raise ScenarioError(f"scenario {where}: {parts[0]} is a task's section, not a value; set one of its keys, "
                            f"e.g. --set {parts[0]}.lock.plug_radius=0.007")
    parsed = _parse_yaml(value, where) if value.strip() else None
    nested = parsed
    for part in reversed(parts):
        nested = {part: nested}
    _check_tree(nested, Scenario(), "", where)
    return _load_yaml(Scenario, data=yaml.safe_dump(nested), defaults=scenario, where=where)


def scenario_to_yaml(scenario: Scenario) -> str:
    return yaml_dump_typed(scenario)


def scenario_keys() -> List[dict]:
    """Every key of the packaged default scenario: key, type, default, unit, accepted values, comment."""
    return describe_keys(load_scenario(), _SECTION_CLASSES, {MultibodyPlantConfig: PLANT_COMMENTS})


def _check_task_section(section: str, value, where: str) -> None:
    """A task's own section (TASK_SECTIONS) through that task's checks: known keys and kinds."""
    try:
        check_key_lock_yaml(value, f"{where} ({section})")
    except KeyLockConfigError as e:
        raise ScenarioError(f"scenario {where}: {section}: {e}") from None


def _check_key_path(parts: List[str]) -> None:
    node = Scenario(key_lock=KeyLockConfig())
    for i, part in enumerate(parts):
        names = section_field_names(node)
        if part not in names:
            where = ".".join(parts[:i]) or "the scenario"
            raise ScenarioError(f"unknown scenario key {'.'.join(parts[: i + 1])!r}: {where} has {names}")
        node = getattr(node, part)


class _DuplicateKey(Exception):
    pass


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader (no tags execute), refusing a key given twice in one mapping: YAML keeps the last
    one silently, and a file with `seed: 1` and then `seed: 2` means a mistake, not a choice."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise _DuplicateKey(f"key {key!r} appears twice in one mapping (line {key_node.start_mark.line + 1}); "
                                    "give each key once")
            seen.add(key)
        return super().construct_mapping(node, deep)


def _parse_yaml(text: str, where: str):
    try:
        return yaml.load(text, Loader=_UniqueKeyLoader)
    except _DuplicateKey as e:
        raise ScenarioError(f"scenario {where}: {e}") from None
    except yaml.YAMLError as e:
        raise ScenarioError(f"scenario {where}: not valid YAML ({e})") from None


_PLAIN_KINDS = {list: "a list", dict: "a mapping", str: "a string", bool: "true or false", int: "a number",
                float: "a number", type(None): "null (an empty value)"}


def _plain_kind(value) -> str:
    return _PLAIN_KINDS.get(type(value), "a value")


def _load_document(path: Path, defaults: Scenario, where: str) -> Scenario:
    """One scenario file over `defaults`: empty -> no changes; anything but a mapping of known keys with values
    of the right kinds and ranges -> ScenarioError naming the key."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"scenario {where}: cannot be read ({e})") from None
    data = _parse_yaml(text, where)
    if data is None and _is_empty_document(text):
        return defaults
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario {where}: the top level is {_plain_kind(data)}; expected a mapping of "
                            "scenario keys (e.g. `seed: 1`), or an empty file for no changes")
    if any(key in data for key in LEGACY_PLANT_KEYS):
        data = _moved_into_plant(data, where)
        text = yaml.safe_dump(data)
    _check_tree(data, Scenario(), "", where)
    return _load_yaml(Scenario, data=text, defaults=defaults, where=where)


def _moved_into_plant(data: dict, where: str) -> dict:
    """A scenario mapping with the old top-level plant keys (time_step, ...) moved into its `plant:` section, so
    that scenario files written before the section existed load unchanged."""
    data = dict(data)
    plant = data.get("plant", {})
    if not isinstance(plant, dict):
        return data  # _check_tree reports the section given as a value
    plant = dict(plant)
    for key in LEGACY_PLANT_KEYS:
        if key in data:
            if key in plant:
                raise ScenarioError(f"scenario {where}: {key} is given twice, at the top level and as plant.{key}; "
                                    f"give it once, as plant.{key}")
            plant[key] = _as_drake_reads_it(data.pop(key), getattr(default_plant_config(), key))
    data["plant"] = plant
    return data


def _stored_before_barrett_pid(data: dict) -> bool:
    """A whole stored scenario (scenario_to_yaml writes every key) from before controller.kind and the robot
    section existed: its controller section is the computed-torque gains alone."""
    controller = data.get("controller")
    return isinstance(controller, dict) and "kind" not in controller and "robot" not in data and \
        set(controller) <= {"kp", "kd", "ki"}


def _as_stored_before_barrett_pid(data: dict) -> dict:
    """That stored scenario as it ran: the computed-torque controller with its stored gains, and no joint damping
    (the arm had none). Without this its acceleration gains would load as the PID's torque gains."""
    data = dict(data)
    data["controller"] = {"kind": "computed_torque", "computed_torque": dict(data["controller"])}
    data["robot"] = {"joint_damping": [0.0] * 7}
    return data


def _is_empty_document(text: str) -> bool:
    """Nothing but comments, blank lines or a bare `---`, as opposed to an explicit `null` or `~`."""
    node = yaml.compose(text, Loader=yaml.SafeLoader)
    return node is None or (isinstance(node, yaml.ScalarNode) and node.value == "")


def _check_tree(data: dict, node, prefix: str, where: str) -> None:
    """The YAML mapping `data` against the dataclass `node`: known keys, a mapping for each section, and each
    leaf of the right kind and in range (scenario_fields.FIELD_SPECS) before Drake sees it."""
    names = section_field_names(node)
    for key, value in data.items():
        dotted = prefix + str(key)
        if key not in names:
            section = prefix[:-1] or "the scenario"
            raise ScenarioError(f"scenario {where}: unknown key {dotted!r}: {section} has {names}")
        default = getattr(node, key)
        if dotted in TASK_SECTIONS:
            _check_task_section(dotted, value, where)
            continue
        if is_section(default):
            if not isinstance(value, dict):
                keys = section_field_names(default)
                raise ScenarioError(
                    f"scenario {where}: {dotted} is a section, not a value (it is {_plain_kind(value)}); set one "
                    f"of its keys {keys}, e.g. --set {dotted}.{keys[0]}=...")
            _check_tree(value, default, dotted + ".", where)
            continue
        spec = FIELD_SPECS[dotted]
        value = _as_drake_reads_it(value, default)
        if not _same_kind(value, default):
            shown = "" if value is None else f" ({value!r})"
            raise ScenarioError(f"scenario {where}: {dotted} is {_plain_kind(value)}{shown}; expected "
                                f"{spec.describe()}")
        try:
            check_value(dotted, value, spec)
        except FieldError as e:
            raise ScenarioError(f"scenario {where}: {e}") from None


# YAML 1.2 numbers that PyYAML (YAML 1.1) reads as strings but Drake's parser reads as floats: 1e-3, nan, inf.
_YAML12_FLOAT = re.compile(r"^[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?$|^[-+]?\.?(nan|NaN|NAN|inf|Inf|INF)$")


def _as_drake_reads_it(value, default):
    """A string that Drake reads as a number for a float field (or a list of floats) becomes that number."""
    if isinstance(default, float) and isinstance(value, str) and _YAML12_FLOAT.match(value.strip()):
        return float(value.strip().replace(".nan", "nan").replace(".inf", "inf").replace(".NaN", "nan")
                     .replace(".Inf", "inf").replace(".NAN", "nan").replace(".INF", "inf"))
    if isinstance(default, list) and isinstance(value, list) and default and isinstance(default[0], float):
        return [_as_drake_reads_it(v, default[0]) for v in value]
    return value


def _same_kind(value, default) -> bool:
    """A YAML value can stand for a field whose default is `default` (an int for a float is fine)."""
    if isinstance(default, bool) or isinstance(value, bool):
        return isinstance(value, bool) and isinstance(default, bool)
    if isinstance(default, float):
        return isinstance(value, (int, float))
    if isinstance(default, list) and isinstance(value, list) and default:
        return all(_same_kind(v, default[0]) for v in value)
    return isinstance(value, type(default))


_PYTHON_TYPE_NAMES = {"<class 'float'>": "number", "<class 'int'>": "integer", "<class 'str'>": "string",
                      "<class 'bool'>": "true/false", "<class 'NoneType'>": "null", "<class 'list'>": "list",
                      "<class 'dict'>": "mapping"}


def _load_yaml(schema, *, where: str, **kwargs):
    try:
        return yaml_load_typed(schema=schema, **kwargs)
    except (RuntimeError, ValueError, TypeError, AssertionError, KeyError, OverflowError, yaml.YAMLError) as e:
        # Drake's message names the key and the expected type; keep it in plain words, say which input it came from.
        message = str(e)
        for python_name, plain in _PYTHON_TYPE_NAMES.items():
            message = message.replace(python_name, plain)
        raise ScenarioError(f"scenario {where}: {message}") from None


def _require(ok: bool, field: str, expected: str, value) -> None:
    if not ok:
        raise ScenarioError(f"scenario field {field} = {value!r}: expected {expected}")


def corner_segment_size(c: CardConfig):
    """(width along x_C, height along z_C) in m of the bottom segment that holds a bottom corner, as
    card.layout_segments lays it out (tests/test_card.py checks the two agree): the bottom strip ends at the
    centre of the last height-wise element; the outermost flap is half of a length-wise element, L / (4 n)."""
    n = c.length_elements_per_side
    width = c.length if n == 0 else c.length / (4 * n)
    return width, c.height_element_lengths[-1] / 2


def validate(s: Scenario) -> None:
    """Every field's kind, finiteness and range (scenario_fields.FIELD_SPECS, one table), then the relations
    between fields. Raises ScenarioError naming the field."""
    try:
        check_fields(s)
    except FieldError as e:
        raise ScenarioError(f"scenario field {e}") from None
    if s.key_lock is not None:
        try:
            validate_key_lock(s.key_lock)
        except KeyLockConfigError as e:
            raise ScenarioError(f"scenario field key_lock.{e}") from None
    c = s.card
    _require(c.hydroelastic_modulus > 0 or s.reader.hydroelastic_modulus > 0, "card.hydroelastic_modulus",
             "> 0 unless reader.hydroelastic_modulus > 0 (two rigid bodies make no hydroelastic contact)",
             c.hydroelastic_modulus)
    free = c.height - c.grip_band
    _require(free > 0, "card.grip_band", f"< card.height = {c.height} m", c.grip_band)
    _require(abs(sum(c.height_element_lengths) - free) < 1e-6, "card.height_element_lengths",
             f"lengths summing to card.height - card.grip_band = {free:.5f} m", c.height_element_lengths)
    width, height = corner_segment_size(c)
    _require(c.corner_radius < min(width, height), "card.corner_radius",
             f"< the size of the segment that holds a bottom corner ({width:.5f} m along the length, card.length / "
             f"(4 card.length_elements_per_side); {height:.5f} m high, half the last of card.height_element_lengths)",
             c.corner_radius)
    r = s.reader
    _require(r.gap > c.thickness, "reader.gap", f"wider than the card (card.thickness = {c.thickness} m)", r.gap)
    _require(r.gap < r.body_width - 2e-3, "reader.gap", f"narrower than the body ({r.body_width} m) minus 2 mm walls",
             r.gap)
    _require(r.depth < r.body_height - 2e-3, "reader.depth", f"< reader.body_height - 2 mm = {r.body_height - 2e-3} m",
             r.depth)
    _require(r.head_height < r.depth, "reader.head_height", f"below the top face (reader.depth = {r.depth} m)",
             r.head_height)
    _validate_slot_shape(r)
    _validate_head(r, c)
    _require(r.speed_min < r.speed_max, "reader.speed_min", f"< reader.speed_max = {r.speed_max}", r.speed_min)
    _require(r.stop_speed < r.speed_min, "reader.stop_speed", f"< reader.speed_min = {r.speed_min} (stopped and "
             "too slow stay distinct)", r.stop_speed)
    _require(r.speed_window >= s.time_step, "reader.speed_window", f">= time_step = {s.time_step} s (one sample)",
             r.speed_window)
    _require(r.reverse_distance < r.start_travel, "reader.reverse_distance",
             f"< reader.start_travel = {r.start_travel} m", r.reverse_distance)
    try:
        check_geometry(s.anchors)
    except AnchorError as e:
        raise ScenarioError(f"scenario field {e}") from None


def _validate_slot_shape(r: ReaderConfig) -> None:
    """The flare: no narrower than the straight gap, the straight part inside the body, walls left at the ends."""
    _require(r.lead_in_gap >= r.gap, "reader.lead_in_gap", f">= reader.gap = {r.gap} m (the slot only widens)",
             r.lead_in_gap)
    _require(r.lead_in_gap < r.body_width - 2e-3, "reader.lead_in_gap",
             f"narrower than the body ({r.body_width} m) minus 2 mm walls", r.lead_in_gap)
    _require(r.straight_half_length < r.body_length / 2, "reader.straight_half_length",
             f"< reader.body_length / 2 = {r.body_length / 2} m (a flare needs room before the end faces)",
             r.straight_half_length)


def _validate_head(r: ReaderConfig, c: CardConfig) -> None:
    """The sprung head fits in the straight part of its wall and leaves the card room in the gap."""
    if r.head_travel == 0:
        return  # the rigid, flush head: none of the spring's fields is used
    play = (r.gap - c.thickness) / 2
    _require(r.head_protrusion < play, "reader.head_protrusion",
             f"< (reader.gap - card.thickness) / 2 = {play:.6g} m (the card must pass the head)", r.head_protrusion)
    _require(r.head_length / 2 < r.straight_half_length, "reader.head_length",
             f"< 2 * reader.straight_half_length = {2 * r.straight_half_length} m (the head sits in the straight "
             "part)", r.head_length)
    _require(r.head_face_height / 2 < min(r.head_height, r.depth - r.head_height), "reader.head_face_height",
             f"< 2 * {min(r.head_height, r.depth - r.head_height):.6g} m (the face between the floor and the top "
             "face, centred on reader.head_height)", r.head_face_height)
    wall = (r.body_width - r.gap) / 2
    _require(r.head_travel + r.head_protrusion + HEAD_BODY_DEPTH < wall - 1e-3, "reader.head_travel",
             f"< {wall - 1e-3 - HEAD_BODY_DEPTH - r.head_protrusion:.6g} m (the head's pocket, its "
             f"{HEAD_BODY_DEPTH} m body and travel, inside the wall with 1 mm to spare)", r.head_travel)

