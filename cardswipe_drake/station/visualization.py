"""Meshcat (Drake's own, bound to localhost), diagram pictures, and the hand-posing view."""

import contextlib
import shutil
import subprocess
import time
from pathlib import Path
from typing import Optional

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams

from cardswipe_drake.station.inspection import add_view_buttons, frame_camera, poll_view_buttons, recording_started, recording_stopped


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


def view_with_sliders(scenario, poll_period: float = 0.05, view: str = "reader", meshcat=None,
                      max_polls: Optional[int] = None) -> Meshcat:
    """The scene in Meshcat with JointSliders for the WAM, printing the card's bottom-edge midpoint in the
    reader frame as the arm is posed (the paper's experimenter backdrove the arm to place the card). Framed
    like a replay (inspection.VIEWS; the Reader view / Slot view buttons switch). Runs until Ctrl-C, or for
    `max_polls` polls (a test's bound); returns the Meshcat."""
    from pydrake.multibody.meshcat import JointSliders
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.geometry import MeshcatVisualizer
    from pydrake.systems.framework import DiagramBuilder

    from cardswipe_drake.world.card import add_card
    from cardswipe_drake.world.robot import WAM_HOME, add_wam_and_hand
    from cardswipe_drake.world.workcell import add_workcell

    meshcat = start_meshcat() if meshcat is None else meshcat
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
    robot = add_wam_and_hand(plant, Parser(plant))
    card = add_card(plant, scenario.card, plant.GetFrameByName("card_grip", robot.hand))
    workcell = add_workcell(plant, scenario.reader)
    plant.Finalize()
    MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    q_default = np.zeros(plant.num_positions())
    q_default[:7] = WAM_HOME
    sliders = builder.AddSystem(JointSliders(meshcat, plant, initial_value=q_default))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    edge = plant.GetBodyByName("card_top", card.instance).body_frame()
    frame_camera(meshcat, workcell.X_WR, view)
    clicks = add_view_buttons(meshcat)
    print(f"Meshcat: {meshcat.web_url()}  (Ctrl-C to stop)")
    last_printed = None
    polls = 0
    try:
        while max_polls is None or polls < max_polls:
            polls += 1
            poll_view_buttons(meshcat, workcell.X_WR, clicks)
            q = sliders.get_output_port().Eval(sliders.GetMyContextFromRoot(context))
            plant.SetPositions(plant_context, q)
            diagram.ForcedPublish(context)
            p_R = workcell.X_WR.inverse() @ plant.CalcRelativeTransform(plant_context, plant.world_frame(),
                                                                         edge).translation()
            if last_printed is None or np.linalg.norm(p_R - last_printed) > 1e-4:  # moved by 0.1 mm
                print(f"card bottom-edge midpoint in R [mm]: {np.round(1e3 * p_R, 1)}   q = {np.round(q[:7], 3)}")
                last_printed = p_R
            time.sleep(poll_period)
    except KeyboardInterrupt:
        pass
    return meshcat
