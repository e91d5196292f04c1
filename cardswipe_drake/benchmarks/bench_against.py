"""Benchmarks against another revision: a temporary `git worktree` of REV, its own benchmark script run in its
own process (importing REV's package, not this one), in the same run as this revision's, so that the ratios
see the same machine load. Used by scripts/bench_sim.py and scripts/bench_trial.py (`--against REV`)."""

import contextlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Iterator, List

REPOSITORY = Path(__file__).resolve().parents[2]  # benchmarks/ -> cardswipe_drake/ -> the checkout


class AgainstError(RuntimeError):
    """REV cannot be checked out or its benchmark failed; the message says which and why."""


@contextlib.contextmanager
def revision_worktree(revision: str, repository: Path = REPOSITORY) -> Iterator[Path]:
    """A detached worktree of `revision` in a temporary folder, removed afterwards."""
    folder = Path(tempfile.mkdtemp(prefix="bench_against_"))
    worktree = folder / "tree"
    added = subprocess.run(["git", "-C", str(repository), "worktree", "add", "--detach", str(worktree), revision],
                           capture_output=True, text=True)
    if added.returncode != 0:
        folder.rmdir()  # nothing was checked out into it
        raise AgainstError(f"--against {revision}: cannot check it out ({added.stderr.strip()})")
    try:
        yield worktree
    finally:
        subprocess.run(["git", "-C", str(repository), "worktree", "remove", "--force", str(worktree)],
                       capture_output=True, text=True)
        with contextlib.suppress(OSError):
            folder.rmdir()


def run_script_json(worktree: Path, script: str, arguments: List[str], label: str) -> dict:
    """Runs `worktree`/scripts/`script` with --json in its own process, with `worktree` first on the import path
    (its package, not the installed one), and returns the JSON it prints."""
    path = worktree / "scripts" / script
    if not path.is_file():
        raise AgainstError(f"--against {label}: it has no scripts/{script}")
    environment = dict(os.environ, PYTHONPATH=str(worktree), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    run = subprocess.run([sys.executable, str(path), *arguments, "--json"], cwd=worktree, env=environment,
                         capture_output=True, text=True)
    if run.returncode != 0:
        raise AgainstError(f"--against {label}: scripts/{script} exited {run.returncode}: {run.stderr.strip()[-2000:]}")
    try:
        return json.loads(run.stdout[run.stdout.index("{"):])
    except ValueError as error:
        raise AgainstError(f"--against {label}: scripts/{script} printed no JSON ({error})") from None


def revision_name(revision: str, repository: Path = REPOSITORY) -> str:
    """The short hash of `revision` (or `revision` itself when git cannot resolve it)."""
    run = subprocess.run(["git", "-C", str(repository), "rev-parse", "--short", revision], capture_output=True,
                         text=True)
    return run.stdout.strip() or revision
