"""The physics trial runner of a sweep, with the detector's background model shipped as data.

`trials.make_runner` takes the model as a path on the driver's disk, which a Ray node elsewhere does not have.
Here the options carry the model's .npz bytes (base64); a worker writes them once to a content-addressed file
in its temp folder and hands that path on. options: {"detector_model_npz_b64": ..., plus trials.make_runner's}.
"""

import base64
import hashlib
import tempfile
from pathlib import Path
from typing import Optional

from cardswipe_drake.runs import trials

DETECTOR_BYTES_OPTION = "detector_model_npz_b64"


def detector_option(model_path) -> dict:
    """The runner options that ship the model at `model_path` (on the driver) as data."""
    return {DETECTOR_BYTES_OPTION: base64.b64encode(Path(model_path).read_bytes()).decode("ascii")}


def _materialise(encoded: str) -> str:
    data = base64.b64decode(encoded.encode("ascii"))
    path = Path(tempfile.gettempdir()) / f"cardswipe-detector-{hashlib.sha256(data).hexdigest()[:16]}.npz"
    if not path.exists() or path.read_bytes() != data:
        partial = path.with_suffix(f".{id(data)}.part")
        partial.write_bytes(data)
        partial.replace(path)  # atomic: two workers of one node may write it at once
    return str(path)


def make_runner(scenario_yaml: str, options: Optional[dict] = None):
    options = dict(options or {})
    encoded = options.pop(DETECTOR_BYTES_OPTION, None)
    if encoded is not None:
        options["detector_model"] = _materialise(encoded)
    return trials.make_runner(scenario_yaml, options)
