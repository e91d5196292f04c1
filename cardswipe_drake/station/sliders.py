"""`cardswipe view`: the scene in Meshcat with a slider per joint, printing where the card's edge is."""

import time
from typing import Optional

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer
from pydrake.multibody.meshcat import JointSliders
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.framework import DiagramBuilder

from cardswipe_drake.station.build import add_models
from cardswipe_drake.station.inspection_scene import add_view_buttons, frame_camera, poll_view_buttons
from cardswipe_drake.station.visualization import start_meshcat
from cardswipe_drake.world.card import card_frame
from cardswipe_drake.world.robot import WAM_HOME


def view_with_sliders(scenario, poll_period: float = 0.05, view: str = "reader", meshcat=None,
                      max_polls: Optional[int] = None) -> Meshcat:
    """The scene in Meshcat with JointSliders for the WAM, printing the card's bottom-edge midpoint in the
    reader frame as the arm is posed (the paper's experimenter backdrove the arm to place the card). Framed
    like a replay (inspection.VIEWS; the Reader view / Slot view buttons switch). Runs until Ctrl-C, or for
    `max_polls` polls (a test's bound); returns the Meshcat."""
    meshcat = start_meshcat() if meshcat is None else meshcat
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
    _, models = add_models(plant, scenario)
    card, workcell = models.card, models.workcell
    plant.Finalize()
    MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    q_default = np.zeros(plant.num_positions())
    q_default[:7] = WAM_HOME
    sliders = builder.AddSystem(JointSliders(meshcat, plant, initial_value=q_default))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    edge = card_frame(plant, card)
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
