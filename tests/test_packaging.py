"""A wheel holds every subpackage: pyproject.toml lists its packages explicitly, and an editable install imports a
subpackage that the list forgot, so only this check notices before a user's `pip install .` does."""

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_subpackage_of_the_package_is_listed_in_pyproject():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    on_disk = {".".join(init.parent.relative_to(ROOT).parts)
               for init in (ROOT / "cardswipe_drake").rglob("__init__.py")}
    assert on_disk, "no package found under cardswipe_drake/"
    assert on_disk <= listed, f"missing from pyproject's packages: {sorted(on_disk - listed)}"
