"""Output paths checked before any work: a run that simulates for minutes must not fail at its last step
because its output cannot be written (a missing folder, a file where a folder is wanted, /proc)."""

import tempfile
from pathlib import Path


class OutputPathError(ValueError):
    """An output path cannot be written; the message names the option."""


def check_output_file(path, option: str) -> Path:
    """`path` can be written as a file: its folder exists and takes files; an existing regular file there is
    replaced (as a new calibration replaces the old model). Raises OutputPathError naming `option`."""
    target = Path(path)
    if target.is_dir():
        raise OutputPathError(f"{option} {path}: is a folder; expected a file name")
    if target.exists() and not target.is_file():
        raise OutputPathError(f"{option} {path}: exists and is not a regular file")
    folder = target.absolute().parent
    if not folder.exists():
        raise OutputPathError(f"{option} {path}: the folder {folder} does not exist; create it first")
    if not folder.is_dir():
        raise OutputPathError(f"{option} {path}: {folder} is a file, not a folder")
    _check_writable(folder, option, path)
    return target


def check_output_folder(path, option: str) -> Path:
    """`path` is, or can be created as, a folder that takes files. Raises OutputPathError naming `option`."""
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise OutputPathError(f"{option} {path}: is a file, not a folder; choose a folder name")
    existing = target.absolute()
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise OutputPathError(f"{option} {path}: {existing} is a file, not a folder")
    _check_writable(existing, option, path)
    return target


def _check_writable(folder: Path, option: str, path) -> None:
    try:
        with tempfile.TemporaryFile(dir=folder, prefix=".cardswipe-write-check-"):
            pass
    except OSError as e:
        raise OutputPathError(f"{option} {path}: cannot write in {folder} ({e.strerror or e})") from None
