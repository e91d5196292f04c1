"""The key-and-lock task's parameters (issue 13): one dataclass tree, its checks and its YAML readers; the
scenario's `key_lock` section (Scenario.key_lock, set when `task: key-lock`).

It lives beside the package's Scenario rather than under tasks/ because scenario.py types its `key_lock`
section with it, and tasks/ imports scenario.py: here it imports nothing of the package, so there is no cycle.
tasks/key_lock/config.py re-exports it with the loader of the task's flat files (a Scenario with this section).

The sections: `lock`, `locks`, `target_lock`, `blank`, `keys`, `held_key`, `key_damage`, `key_anchors`,
`key_moves`.

Frames (docs/key_lock.md):
  lock frame K: origin at the centre of the keyway's mouth on the plug's face, z_K out of the face toward the
    robot, x_K up (toward the pin chambers and the key's cuts), y_K across the keyway. The plug turns about z_K.
  key frame Y: origin at the middle of the blade's tip, z_Y along the blade toward the bow, x_Y toward the
    bitting edge, y_Y across the blade's thickness. A key seated in the keyway has R_KY = I and its tip at
    z_K = -insertion depth; fully inserted, the shoulder touches the face (depth = blade_length).

Units are SI (m, rad, N m, Pa) unless the name says otherwise (_deg, _mm).
"""

import dataclasses as dc
import math
from typing import List, Optional

import yaml
from pydrake.common.yaml import yaml_load_typed

# EN 1303 (cylinders for locks), category of use 1: "keys shall resist a torque of 2.5 N m and still be
# usable" (as summarised by lockwiki.com/index.php/EN_1303). The figure a key is rated to survive in twist.
EN1303_KEY_TORQUE = 2.5  # N m
# Free-cutting brass C36000, half hard (H02): 0.2% yield strength about 310 MPa (45 ksi), Copper Development
# Association data sheet. Key blanks are brass or nickel silver (stronger); brass is the weaker case.
BRASS_YIELD_STRENGTH = 310e6  # Pa


class KeyLockConfigError(ValueError):
    """A key-lock field is out of range or inconsistent; the message names the field."""


def _named(items, name: str, field: str):
    """The item of `items` whose .name is `name`, else KeyLockConfigError naming `field` and the choices."""
    for item in items:
        if item.name == name:
            return item
    raise KeyLockConfigError(f"{field} = {name!r}: expected one of {[item.name for item in items]}")


@dc.dataclass
class LockPlacement:
    """One lock on the fixture board: where it is and how it is pinned (the rest is LockConfig, shared)."""

    name: str = "lock_1"
    # The keyway's mouth (origin of K) in the world, and the lock's yaw about world z; z_K faces the robot.
    face_position: List[float] = dc.field(default_factory=lambda: [0.78, 0.0, 0.60])  # m
    yaw_deg: float = 0.0
    # The pins' bitting this lock is keyed to: one cut depth per pin chamber, shoulder to tip.
    pinning: List[int] = dc.field(default_factory=lambda: [3, 5, 2, 6, 4])


@dc.dataclass
class LockConfig:
    """The pin-tumbler cylinders' construction, shared by every lock on the board (docs/key_lock.md has the
    drawings and the sources); where each lock is and its pinning are KeyLockConfig.locks."""

    present: bool = True  # False: calibration in mid-air (the locks' collision geometry is removed)
    plug_radius: float = 6.35e-3  # m: a 1/2 in plug, the common residential cylinder
    plug_length: float = 30.0e-3  # m, face to the cam end
    # The keyway profile: the blade's section plus a clearance, with a ward (a rib on the +y_K wall over the
    # upper half) that fills the keys' milled groove, so a blade turned over (180 deg about its axis) or on its
    # side does not enter.
    keyway_clearance: float = 0.2e-3  # m per side
    keyway_depth: float = 28.5e-3  # m from the face to the keyway's floor (the blade's tip stops 0.5 mm short)
    ward_depth: float = 0.8e-3  # m: how far the ward reaches into the blade's thickness (= the keys' groove)
    open_direction: int = 1  # the sense about z_K in which the released plug opens (+1 or -1)
    # Oracle: the plug is held by the pins (a stiff implicit PD at its locked angle) until the right key sits
    # fully inserted; then released.
    hold_stiffness: float = 150.0  # N m/rad: 2.5 N m at 1 deg, the play of pins in their chambers
    hold_damping: float = 0.01  # N m s/rad
    insert_tolerance: float = 0.5e-3  # m short of full depth that still counts as fully inserted
    release_angle_deg: float = 2.0  # the pins reach the shear line only with the plug within this of locked
    success_angle_deg: float = 80.0  # the "at least 80 deg"
    jam_roll_deg: float = 10.0  # a key rolled more than this relative to the plug is jammed, not turning it
    # Brass (plug) 8500 kg/m^3; contact: compliant hydroelastic, like the reader (3e8 Pa) and a brass key (1e8).
    density: float = 8500.0  # kg/m^3
    hydroelastic_modulus: float = 1.0e9  # Pa
    friction: float = 0.2


@dc.dataclass
class KeyConfig:
    """One key: a brass blank of the lock's keyway (issue: about 2 mm thick, 8 mm tall, 25-30 mm long) and its
    bitting. Cut depths are the lock's steps; spacing and first-cut position follow Kwikset's KW1 chart
    (0.150 in spacing, first cut 0.247 in from the shoulder, 0.023 in per step), as published in locksmiths'
    depth-and-space charts."""

    name: str = "key_a"
    bitting: List[int] = dc.field(default_factory=lambda: [3, 5, 2, 6, 4])


@dc.dataclass
class KeyBlankConfig:
    """The blank every key is cut from (they share the lock's keyway profile)."""

    blade_length: float = 28.0e-3  # m, shoulder to tip
    blade_height: float = 8.0e-3  # m (x_Y)
    blade_thickness: float = 2.0e-3  # m (y_Y); KW1 is 0.080 in
    groove_depth: float = 0.8e-3  # m milled off the +y_Y face over the blade's upper half (the ward's slot)
    bow_width: float = 24.0e-3  # m (x_Y): the shoulder the key stops on
    bow_height: float = 20.0e-3  # m (z_Y)
    grip_height: float = 12.0e-3  # m: the pinch point (card_grip) sits this far up the bow from the shoulder
    cut_spacing: float = 3.81e-3  # m (0.150 in)
    first_cut: float = 6.27e-3  # m from the shoulder (0.247 in)
    cut_step: float = 0.584e-3  # m per depth step (0.023 in)
    density: float = 8500.0  # kg/m^3, brass
    yield_strength: float = BRASS_YIELD_STRENGTH  # Pa
    hydroelastic_modulus: float = 1.0e9  # Pa
    friction: float = 0.2


@dc.dataclass
class KeyDamageConfig:
    """The experimenter: a bent or twisted key, or a locked plug forced. Moments at the blade's shoulder."""

    # Twist about the blade's axis: EN 1303's 2.5 N m is what a key is rated to survive.
    max_blade_torsion: float = EN1303_KEY_TORQUE  # N m
    # Bending: the blade's first yield, sigma_y * b h^2 / 6 of its full section, is used when this is 0.
    max_blade_bending: float = 0.0  # N m (0: from key blank.yield_strength)
    max_locked_plug_torque: float = EN1303_KEY_TORQUE  # N m on a locked plug


@dc.dataclass
class KeyAnchorsConfig:
    """Where the four anchors of each phase sit relative to the lock (the key's tip in K; docs/key_lock.md)."""

    start_distance: float = 0.10  # m: the tip this far out from the face
    start_half_width: float = 5.0e-3  # m: the start rectangle, +- across (y_K) and +- up (x_K)
    insert_half_width: float = 1.0e-3  # m: the insert's aim +- across and +- up at full depth
    insert_depth_offset: float = 0.0  # m beyond full depth (> 0 presses the shoulder into the face)
    turn_low_deg: float = 45.0  # the turn's angles, in the lock's open direction
    turn_high_deg: float = 110.0
    turn_depth_half_range: float = 0.5e-3  # m: +- along z_K at the turn


@dc.dataclass
class KeyMoveDurations:
    start: float = 0.7  # s
    insert: float = 0.8  # s: 10 cm of straight line into a 0.2 mm clearance
    turn: float = 0.8  # s for up to 110 deg (J7's limit is 1.05 rad/s)
    back: float = 0.6  # s


@dc.dataclass
class KeyLockConfig:
    lock: LockConfig = dc.field(default_factory=LockConfig)
    # The locks on the board, 6 cm apart; a trial aims at `target_lock` (its oracle, its damage, its anchors).
    locks: List[LockPlacement] = dc.field(default_factory=lambda: [
        LockPlacement("lock_1", [0.78, 0.0, 0.60], 0.0, [3, 5, 2, 6, 4]),
        LockPlacement("lock_2", [0.78, 0.06, 0.60], 0.0, [6, 2, 4, 1, 3])])
    target_lock: str = "lock_1"
    blank: KeyBlankConfig = dc.field(default_factory=KeyBlankConfig)
    keys: List[KeyConfig] = dc.field(default_factory=lambda: [
        KeyConfig("key_a", [3, 5, 2, 6, 4]), KeyConfig("key_b", [3, 5, 2, 6, 1]), KeyConfig("key_c", [6, 2, 4, 1, 3])])
    held_key: str = "key_a"  # the key in the hand
    key_damage: KeyDamageConfig = dc.field(default_factory=KeyDamageConfig)
    key_anchors: KeyAnchorsConfig = dc.field(default_factory=KeyAnchorsConfig)
    key_moves: KeyMoveDurations = dc.field(default_factory=KeyMoveDurations)

    def key(self, name: Optional[str] = None) -> KeyConfig:
        return _named(self.keys, self.held_key if name is None else name, "held_key")

    def placement(self, name: Optional[str] = None) -> LockPlacement:
        return _named(self.locks, self.target_lock if name is None else name, "target_lock")

    def fits(self, key_name: Optional[str] = None, lock_name: Optional[str] = None) -> bool:
        """Whether the key's bitting (default: the held key's) lifts every pin stack of the lock (default: the
        target) to the shear line."""
        return list(self.key(key_name).bitting) == list(self.placement(lock_name).pinning)

    def max_blade_bending(self) -> float:
        """N m: the blade's bending moment at first yield in its thin direction (unless configured)."""
        if self.key_damage.max_blade_bending > 0:
            return self.key_damage.max_blade_bending
        b = self.blank
        return b.yield_strength * b.blade_height * b.blade_thickness ** 2 / 6.0


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _require(ok: bool, field: str, expected: str, value) -> None:
    if not ok:
        raise KeyLockConfigError(f"{field} = {value!r}: expected {expected}")


def validate(config: KeyLockConfig) -> KeyLockConfig:
    """Every field's kind and range, then the relations between them; raises KeyLockConfigError naming it."""
    for section in ("lock", "blank", "key_damage", "key_anchors", "key_moves"):
        for f in dc.fields(getattr(config, section)):
            value = getattr(getattr(config, section), f.name)
            name = f"{section}.{f.name}"
            if isinstance(f.default, float):
                _require(_number(value), name, "a finite number", value)
    lock, blank = config.lock, config.blank
    _require(isinstance(lock.present, bool), "lock.present", "true or false", lock.present)
    _require(lock.open_direction in (-1, 1) and not isinstance(lock.open_direction, bool), "lock.open_direction",
             "-1 or +1", lock.open_direction)
    for name in ("plug_radius", "plug_length", "keyway_clearance", "keyway_depth", "ward_depth", "hold_stiffness",
                 "insert_tolerance", "release_angle_deg", "density", "hydroelastic_modulus"):
        _require(getattr(lock, name) > 0, f"lock.{name}", "> 0", getattr(lock, name))
    for name in ("hold_damping", "friction"):
        _require(getattr(lock, name) >= 0, f"lock.{name}", ">= 0", getattr(lock, name))
    _require(0 < lock.success_angle_deg < 180, "lock.success_angle_deg", "in (0, 180)", lock.success_angle_deg)
    _require(0 < lock.jam_roll_deg < 90, "lock.jam_roll_deg", "in (0, 90)", lock.jam_roll_deg)
    for name in ("blade_length", "blade_height", "blade_thickness", "groove_depth", "bow_width", "bow_height",
                 "grip_height", "cut_spacing", "first_cut", "cut_step", "density", "yield_strength",
                 "hydroelastic_modulus"):
        _require(getattr(blank, name) > 0, f"blank.{name}", "> 0", getattr(blank, name))
    _require(blank.groove_depth < blank.blade_thickness / 2, "blank.groove_depth",
             f"< half the blade's thickness ({blank.blade_thickness / 2} m)", blank.groove_depth)
    _require(lock.ward_depth <= blank.groove_depth, "lock.ward_depth",
             f"<= blank.groove_depth = {blank.groove_depth} m (the ward must fit the keys' groove)", lock.ward_depth)
    _require(blank.blade_length < lock.keyway_depth, "blank.blade_length",
             f"< lock.keyway_depth = {lock.keyway_depth} m (the shoulder, not the tip, stops the key)",
             blank.blade_length)
    _require(lock.keyway_depth < lock.plug_length, "lock.keyway_depth", f"< lock.plug_length = {lock.plug_length}",
             lock.keyway_depth)
    half_diagonal = math.hypot(blank.blade_height / 2 + lock.keyway_clearance,
                               blank.blade_thickness / 2 + lock.keyway_clearance)
    _require(half_diagonal < lock.plug_radius - 1e-3, "lock.plug_radius",
             f"> the keyway's half-diagonal + 1 mm wall ({half_diagonal + 1e-3:.5f} m)", lock.plug_radius)
    _require(blank.bow_width > 2 * lock.plug_radius, "blank.bow_width",
             f"> the plug's diameter ({2 * lock.plug_radius} m), so the shoulder stops on the face", blank.bow_width)
    _require(0 < blank.grip_height < blank.bow_height, "blank.grip_height", f"in (0, blank.bow_height = "
             f"{blank.bow_height})", blank.grip_height)
    lock_names = [p.name for p in config.locks]
    _require(len(lock_names) >= 1 and len(set(lock_names)) == len(lock_names)
             and all(isinstance(n, str) and n != "" for n in lock_names), "locks",
             "at least one lock, names non-empty and unique", lock_names)
    _require(config.target_lock in lock_names, "target_lock", f"one of {lock_names}", config.target_lock)
    pins = len(config.locks[0].pinning)
    for p in config.locks:
        where = f"locks[{p.name}]"
        _require(len(p.face_position) == 3 and all(_number(v) for v in p.face_position), f"{where}.face_position",
                 "three finite numbers (m, world)", p.face_position)
        _require(_number(p.yaw_deg) and -180.0 <= p.yaw_deg <= 180.0, f"{where}.yaw_deg", "a number in [-180, 180]",
                 p.yaw_deg)
        _require(len(p.pinning) == pins and pins >= 1 and all(
            isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 9 for c in p.pinning), f"{where}.pinning",
            f"{pins} cut depths (as many as the first lock's), integers 0-9", p.pinning)
        _require(blank.first_cut + (pins - 1) * blank.cut_spacing < blank.blade_length, f"{where}.pinning",
                 f"at most as many pins as cuts fit on the blade ({blank.blade_length} m)", p.pinning)
        _require(max(p.pinning) * blank.cut_step < blank.blade_height / 2, "blank.cut_step",
                 "cuts no deeper than half the blade's height", blank.cut_step)
    for i, a in enumerate(config.locks):
        for b in config.locks[i + 1:]:
            apart = math.dist(a.face_position, b.face_position)
            _require(apart >= 0.035, f"locks[{b.name}].face_position",
                     f"at least 35 mm from locks[{a.name}] (the housings are 30 mm wide), got {apart:.3f} m",
                     b.face_position)
    names = [k.name for k in config.keys]
    _require(1 <= len(names) and len(set(names)) == len(names), "keys", "at least one key, names unique", names)
    for key in config.keys:
        _require(isinstance(key.name, str) and key.name != "", "keys[].name", "a non-empty string", key.name)
        _require(len(key.bitting) == pins and all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 9
                                                  for c in key.bitting),
                 f"keys[{key.name}].bitting", f"{pins} cut depths (one per pin of the locks' pinning), integers 0-9",
                 key.bitting)
    _require(config.held_key in names, "held_key", f"one of {names}", config.held_key)
    for name in ("max_blade_torsion", "max_locked_plug_torque"):
        _require(getattr(config.key_damage, name) > 0, f"key_damage.{name}", "> 0 N m",
                 getattr(config.key_damage, name))
    _require(config.key_damage.max_blade_bending >= 0, "key_damage.max_blade_bending", ">= 0 N m (0: from the "
             "blade's yield)", config.key_damage.max_blade_bending)
    a = config.key_anchors
    for name in ("start_distance", "start_half_width", "insert_half_width", "turn_depth_half_range"):
        _require(getattr(a, name) > 0, f"key_anchors.{name}", "> 0 m", getattr(a, name))
    _require(a.start_distance > blank.blade_length, "key_anchors.start_distance",
             f"> blank.blade_length = {blank.blade_length} m (the tip starts outside)", a.start_distance)
    _require(0 <= a.turn_low_deg < a.turn_high_deg <= 170, "key_anchors.turn_low_deg",
             f"in [0, turn_high_deg = {a.turn_high_deg}) with turn_high_deg <= 170", a.turn_low_deg)
    for f in dc.fields(config.key_moves):
        _require(0 < getattr(config.key_moves, f.name) <= 10, f"key_moves.{f.name}", "in (0, 10] s",
                 getattr(config.key_moves, f.name))
    return config


_TASK_KEYS = {f.name for f in dc.fields(KeyLockConfig)}
_LIST_ITEMS = {"keys": KeyConfig, "locks": LockPlacement}


def _kind(value) -> str:
    return {bool: "true/false", int: "an integer", float: "a number", str: "a string", list: "a list",
            dict: "a mapping", type(None): "null"}.get(type(value), type(value).__name__)


def _check_kinds(data: dict, node, prefix: str, where: str) -> None:
    """The YAML mapping `data` against the dataclass `node`, before yaml_load_typed sees it: known keys, a mapping
    for each section and each list entry, a value of the default's kind for each leaf (a number for a float,
    an integer for an int, true/false for a bool, a string, a list). Raises KeyLockConfigError naming the key."""
    names = {f.name: f for f in dc.fields(node)}
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        if key not in names:
            raise KeyLockConfigError(f"key-lock scenario {where}: unknown key {dotted!r}: "
                                     f"{prefix[:-1] or 'the task'} has {sorted(names)}")
        default = getattr(node, key)
        if dc.is_dataclass(default):
            if not isinstance(value, dict):
                raise KeyLockConfigError(f"key-lock scenario {where}: {dotted} is a section: expected a mapping of "
                                         f"its keys, got {_kind(value)} ({value!r})")
            _check_kinds(value, default, dotted + ".", where)
        elif key in _LIST_ITEMS and not prefix:
            if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
                raise KeyLockConfigError(f"key-lock scenario {where}: {dotted}: expected a list of mappings, got "
                                         f"{value!r}")
            for i, item in enumerate(value):
                _check_kinds(item, _LIST_ITEMS[key](), f"{dotted}[{i}].", where)
        elif not _same_kind(value, default):
            expected = _kind(default)
            if isinstance(default, list) and default:
                expected += " of integers" if isinstance(default[0], int) else " of numbers"
            raise KeyLockConfigError(f"key-lock scenario {where}: {dotted} is {_kind(value)} ({value!r}); expected "
                                     f"{expected}")


def check_key_lock_yaml(data, where: str) -> None:
    """The scenario's `key_lock` section as YAML gave it (a mapping of this tree's keys), before Drake reads it."""
    if not isinstance(data, dict):
        raise KeyLockConfigError(f"key-lock scenario {where}: expected a mapping of the task's keys "
                                 f"{sorted(_TASK_KEYS)}, got {_kind(data)} ({data!r})")
    _check_kinds(data, KeyLockConfig(), "", where)


def _same_kind(value, default) -> bool:
    if isinstance(default, bool) or isinstance(value, bool):
        return isinstance(value, bool) and isinstance(default, bool)
    if isinstance(default, float):
        return isinstance(value, (int, float))
    if isinstance(default, int):
        return isinstance(value, int)
    if isinstance(default, list):
        item = default[0] if default else 0.0
        return isinstance(value, list) and all(_same_kind(v, item) for v in value)
    return isinstance(value, type(default))


class _DuplicateKey(Exception):
    pass


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a key given twice in one mapping (YAML would keep the last silently), as
    the package's scenario loader does."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise _DuplicateKey(f"key {key!r} appears twice in one mapping (line {key_node.start_mark.line + 1})")
            seen.add(key)
        return super().construct_mapping(node, deep)
def _typed(text: str, defaults: KeyLockConfig, where: str) -> KeyLockConfig:
    try:
        return yaml_load_typed(schema=KeyLockConfig, data=text, defaults=defaults)
    except (RuntimeError, ValueError, TypeError, KeyError, AssertionError, yaml.YAMLError) as e:
        raise KeyLockConfigError(f"key-lock scenario {where}: {e}") from None


def _task_override(task: KeyLockConfig, override: str) -> KeyLockConfig:
    key, sep, value = override.partition("=")
    if not sep or not key.strip():
        raise KeyLockConfigError(f"override {override!r}: expected key=value, e.g. target_lock=lock_2")
    parts = key.strip().split(".")
    node = KeyLockConfig()
    for i, part in enumerate(parts):
        names = [f.name for f in dc.fields(node)] if dc.is_dataclass(node) else []
        if part not in names:
            raise KeyLockConfigError(f"unknown key-lock key {'.'.join(parts[:i + 1])!r}: "
                                     f"{'.'.join(parts[:i]) or 'the task'} has {names}")
        node = getattr(node, part)
    try:
        nested = yaml.load(value, Loader=_UniqueKeyLoader) if value.strip() else None
    except (yaml.YAMLError, _DuplicateKey) as e:
        raise KeyLockConfigError(f"override {override!r}: not valid YAML ({e})") from None
    for part in reversed(parts):
        nested = {part: nested}
    _check_kinds(nested, KeyLockConfig(), "", f"--set {override}")
    return _typed(yaml.safe_dump(nested), task, f"--set {override}")
