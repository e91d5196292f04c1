"""The loader of the key-and-lock task's flat files, and the task's changes to a scenario (the key in the hand, the
calibration world). The tree itself, its frames, units, checks and YAML readers live in world/key_lock_config.py
(the scenario's `key_lock` section); this module re-exports its names for the task's modules. A flat file such as
scenarios/key-lock.yaml holds both: its top-level keys that name a Scenario field go to the Scenario (through the
package's own loader and checks), the others to its `key_lock` section. What it returns is a Scenario with
`task: key-lock`, which station.build.build_station builds.
"""

import dataclasses as dc
import tempfile
from pathlib import Path
from typing import List, Optional

import yaml

from cardswipe_drake.scenario import LEGACY_PLANT_KEYS, Scenario, load_scenario
from cardswipe_drake.world.key_lock_config import (  # noqa: F401 (re-exported: the stage-1 modules' names)
    BRASS_YIELD_STRENGTH, EN1303_KEY_TORQUE, KeyAnchorsConfig, KeyBlankConfig, KeyConfig, KeyDamageConfig,
    KeyLockConfig, KeyLockConfigError, KeyMoveDurations, LockConfig, LockPlacement, _DuplicateKey, _TASK_KEYS,
    _UniqueKeyLoader, _check_kinds, _task_override, _typed, validate)

TASK_NAME = "key-lock"  # the scenario's `task:` (tasks.key_lock.task.KeyLockTask.name)


# The old top-level plant keys (time_step, ...) too: load_scenario moves them into the `plant:` section.
_SCENARIO_KEYS = {f.name for f in dc.fields(Scenario)} | set(LEGACY_PLANT_KEYS)


def load_key_lock_scenario(path: Optional[str | Path] = None, overrides: Optional[List[str]] = None,
                           task_overrides: Optional[List[str]] = None) -> Scenario:
    """The package's default Scenario and KeyLockConfig's defaults, then `path` (a YAML mapping whose keys are
    Scenario fields or KeyLockConfig fields), then `overrides` (Scenario "a.b=v") and `task_overrides`
    ("target_lock=lock_2"); validated. Returns the Scenario with `task: key-lock` and the tree as its `key_lock`
    section. Raises ScenarioError or KeyLockConfigError naming the field."""
    base_text, task_text = "", ""
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise KeyLockConfigError(f"scenario file {path}: no such file")
        try:
            data = yaml.load(path.read_text(encoding="utf-8"), Loader=_UniqueKeyLoader)
        except (OSError, UnicodeDecodeError, yaml.YAMLError, _DuplicateKey) as e:
            raise KeyLockConfigError(f"scenario file {path}: cannot be read as YAML ({e})") from None
        data = {} if data is None else data
        if not isinstance(data, dict):
            raise KeyLockConfigError(f"scenario file {path}: expected a mapping of keys at the top level")
        unknown = sorted(set(data) - _TASK_KEYS - _SCENARIO_KEYS, key=str)
        if unknown:
            raise KeyLockConfigError(f"scenario file {path}: unknown key {unknown[0]!r}: expected a Scenario key "
                                     f"{sorted(_SCENARIO_KEYS)} or a key-lock key {sorted(_TASK_KEYS)}")
        _check_kinds({k: v for k, v in data.items() if k in _TASK_KEYS}, KeyLockConfig(), "", f"file {path}")
        base_text = yaml.safe_dump({k: v for k, v in data.items() if k in _SCENARIO_KEYS})
        task_text = yaml.safe_dump({k: v for k, v in data.items() if k in _TASK_KEYS})
    base = load_scenario(None, overrides)
    if base_text.strip() not in ("", "{}"):
        base = _with_base_file(base_text, overrides)
    task = KeyLockConfig()
    if task_text.strip() not in ("", "{}"):
        task = _typed(task_text, task, f"file {path}")
    for override in task_overrides or []:
        task = _task_override(task, override)
    return dc.replace(base, task=TASK_NAME, key_lock=validate(task))


def key_lock_section(scenario: Scenario) -> KeyLockConfig:
    """The scenario's key_lock section, or the task's defaults (scenarios/key-lock.yaml writes them out)."""
    return scenario.key_lock if scenario.key_lock is not None else KeyLockConfig()


def _with_base_file(text: str, overrides: Optional[List[str]]) -> Scenario:
    """The Scenario part of a key-lock file, through the package's own loader (its checks and messages)."""
    with tempfile.NamedTemporaryFile("w", suffix=".yaml", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        return load_scenario(f.name, overrides)


def mid_air(scenario: Scenario) -> Scenario:
    """The calibration world: the locks' collision geometry removed (the card's reader.present=false)."""
    config = key_lock_section(scenario)
    return dc.replace(scenario, key_lock=dc.replace(config, lock=dc.replace(config.lock, present=False)))


def with_held_key(scenario: Scenario, name: str, target_lock: Optional[str] = None) -> Scenario:
    """The same world with `name` in the hand (and, if given, `target_lock` the trial's lock). Raises
    KeyLockConfigError naming the field when the key or lock is not in the section."""
    config = key_lock_section(scenario)
    config = dc.replace(config, held_key=name, target_lock=target_lock or config.target_lock)
    return dc.replace(scenario, key_lock=validate(config))


__all__ = ["LockPlacement", "LockConfig", "KeyConfig", "KeyBlankConfig", "KeyDamageConfig", "KeyAnchorsConfig",
           "KeyMoveDurations", "KeyLockConfig", "KeyLockConfigError", "load_key_lock_scenario", "key_lock_section",
           "validate", "mid_air", "with_held_key"]
