"""Meshcat (Drake's own, bound to localhost), diagram pictures, and the hand-posing view."""

import contextlib
import shutil
import subprocess
from pathlib import Path


from pydrake.geometry import Meshcat, MeshcatParams

from cardswipe_drake.station.inspection_scene import recording_started, recording_stopped


def start_meshcat(port=None) -> Meshcat:
    """Drake's Meshcat server, listening on localhost only."""
    return Meshcat(MeshcatParams(host="localhost", port=port))


@contextlib.contextmanager
def meshcat_recording(meshcat, html_path, frames_per_second: float = 50.0, decorate=None):
    """Records what Meshcat shows inside the `with` block and writes it as a self-contained HTML replay to
    html_path (nothing happens when either is None). `decorate(page) -> page`, when given, edits the page
    before it is written (e.g. inspection.TrialInspector.decorate_replay, called after the block has run)."""
    if meshcat is None or not html_path:
        yield
        return
    meshcat.StartRecording(frames_per_second=frames_per_second)
    recording_started(meshcat)
    try:
        yield
    finally:
        recording_stopped(meshcat)
        meshcat.StopRecording()
        meshcat.PublishRecording()
        page = meshcat.StaticHtml()
        Path(html_path).write_text(decorate(page) if decorate is not None else page)


class DiagramOutputError(ValueError):
    """The diagram cannot be drawn to the requested file (its kind, or Graphviz missing)."""


def check_diagram_output(out: str) -> str:
    """The picture format of `out` ("svg", "png", "pdf" or "dot"), checked before the diagram is built: raises
    DiagramOutputError for another suffix, or when Graphviz's `dot` is needed and not installed."""
    fmt = Path(out).suffix.lstrip(".").lower()
    if fmt not in ("svg", "png", "pdf", "dot"):
        raise DiagramOutputError(f"--out {out}: expected a .svg, .png, .pdf or .dot file name")
    if fmt != "dot" and shutil.which("dot") is None:
        raise DiagramOutputError(f"--out {out}: drawing a .{fmt} needs Graphviz's `dot`, which is not installed "
                                 "(apt-get install graphviz); or write a .dot file")
    return fmt


def write_diagram(diagram, out: str, max_depth: int = 1) -> str:
    """Writes the Diagram's Graphviz picture to out (.svg, .png, .pdf or .dot); returns the path."""
    out_path = Path(out)
    fmt = check_diagram_output(out)
    dot = diagram.GetGraphvizString(max_depth=max_depth)
    if fmt == "dot":
        out_path.write_text(dot)
        return str(out_path)
    subprocess.run(["dot", f"-T{fmt}", "-o", str(out_path)], input=dot.encode(), check=True)
    return str(out_path)
