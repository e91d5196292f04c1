"""Everything an experiment needs, checked before its first trial: the output folder, the detector's model file
and the anchors' inverse kinematics. Each of these used to fail inside every trial instead, so a run exited 0
with N trials stored as errors and a table of 0/N successes."""

from pathlib import Path
from typing import Optional, Sequence

from cardswipe_drake.detection.background_model import BackgroundModel
from cardswipe_drake.experiments.conditions import Condition, ExperimentError
from cardswipe_drake.experiments.runner import check_store
from cardswipe_drake.outputs import check_output_folder
from cardswipe_drake.world.poses import IkError
from cardswipe_drake.scenario import Scenario, with_station
from cardswipe_drake.station.build import build_station
from cardswipe_drake.tasks import get_task


def check_experiment_inputs(scenario: Scenario, conditions: Sequence[Condition], out_dir,
                            detector_model: Optional[str] = None) -> Optional[BackgroundModel]:
    """Raises (outputs.OutputPathError, detector.BackgroundModelFileError, ExperimentError) naming the option or
    field at fault; returns the loaded detector model (None when none is given)."""
    check_output_folder(out_dir, "--out")
    check_store(out_dir)
    model = None
    if detector_model is not None and any(c.detector for c in conditions):
        model = BackgroundModel.load(detector_model)
    check_anchors_reachable(scenario, conditions)
    return model


def check_anchors_reachable(scenario: Scenario, conditions: Sequence[Condition]) -> None:
    """Solves the anchors and start configurations of every direction and phase list the conditions use, as the
    trials will; an unreachable point raises ExperimentError naming the scenario fields that place it."""
    task = get_task(scenario.task)
    built = {}  # one station per variant's world (the card's variants share one)
    for direction in sorted({c.direction for c in conditions}):
        world = task.scenario_for_variant(scenario, direction)
        if id(world) not in built:
            built[id(world)] = (world, build_station(with_station(world, oracle=False, contact_monitor=False)))
        station = built[id(world)][1]
        try:
            anchors = station.task.anchors(station, direction)
            for phases in sorted({tuple(c.phases) for c in conditions if c.direction == direction}):
                station.task.start_configuration(station, list(phases), direction, anchors)
        except IkError as e:
            if task.name != "card-swipe":
                raise ExperimentError(f"task {task.name}, variant {direction}: the WAM cannot reach the anchors "
                                      f"({e}); see the task's scenario section") from None
            r = scenario.reader
            raise ExperimentError(
                f"reader.slot_floor_position = {list(r.slot_floor_position)} m, reader.yaw_deg = {r.yaw_deg}: the "
                f"WAM cannot reach the anchors there ({e}). Move the reader (reader.slot_floor_position, "
                "reader.yaw_deg) or the anchors (the scenario's anchors section); `cardswipe anchors` shows them"
            ) from None


def relative_to_folder(path, folder) -> str:
    """`path` relative to `folder` when it lies inside it (so the run folder can be moved), else absolute."""
    path, folder = Path(path).resolve(), Path(folder).resolve()
    try:
        return str(path.relative_to(folder))
    except ValueError:
        return str(path)


