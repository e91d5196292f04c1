"""The physics behind an experiment trial: one behavioural sequence on the real station.

`make_runner(scenario_yaml, options)` is the factory experiments.run_conditions calls once per worker process;
the runner it returns builds (and caches) one station per detector setting and slide direction, and runs each
trial from rest at the experiment's start configuration, with the condition's k-NN memory.

options: {"detector_model": path of a BackgroundModel .npz (required for conditions with the detector), relative
                           to options[experiments.RUN_FOLDER_OPTION] (the run folder) or absolute,
          "contact_monitor": False (default) or True: the station's contact statistics, which no trial reads}.

`watch_live(meshcat, realtime_rate)` makes the runners this process builds afterwards show every trial in that
Meshcat, paced (`cardswipe experiment --meshcat`). Watching is not part of a run's identity (it changes no
record), so it is a setting of the process, not one of the stored options.
"""

from pathlib import Path
from typing import Dict, Optional, Tuple


from cardswipe_drake.detection.background_model import BackgroundModel
from cardswipe_drake.runs.sequence import run_sequence
from cardswipe_drake.runs.trial_record import RUN_FOLDER_OPTION, TrialRecord
from cardswipe_drake.scenario import Scenario, scenario_from_yaml, with_station
from cardswipe_drake.sequencing.planner import SequencePlanner
from cardswipe_drake.station.build import build_station
from cardswipe_drake.station.visualization import start_meshcat
from cardswipe_drake.tasks import get_task


_LIVE = {"meshcat": None, "realtime_rate": 0.0, "view": "reader"}


def watch_live(meshcat, realtime_rate: float = 1.0, view: str = "reader") -> None:
    """Show the trials of runners built from now on in `meshcat` (None: stop), at `realtime_rate` (0: unpaced)."""
    _LIVE.update(meshcat=meshcat, realtime_rate=float(realtime_rate), view=view)


class PhysicsTrialRunner:
    """Runs trials of any condition; see experiments.TrialRunner for the contract."""

    def __init__(self, scenario: Scenario, detector_model: Optional[str] = None, contact_monitor: bool = False):
        self._scenario = scenario
        self._contact_monitor = bool(contact_monitor)
        self._detector_path = detector_model
        self._detector = None
        self._stations: Dict[Tuple[bool, str, bool], object] = {}
        self._live = dict(_LIVE)
        self.last_run: Optional[dict] = None

    def _station(self, detector_on: bool, direction: str, record: bool):
        key = (detector_on, direction, record)
        if key not in self._stations:
            detector = self._background_model() if detector_on else None
            meshcat = self._live["meshcat"]
            if record and meshcat is None:
                meshcat = start_meshcat()
            # The variant's world (the key-lock task: which key in the hand, which lock the trial's).
            scenario = get_task(self._scenario.task).scenario_for_variant(self._scenario, direction)
            scenario = with_station(scenario, sequencer=True, contact_monitor=self._contact_monitor,
                                    view=self._live["view"])
            station = build_station(scenario, meshcat=meshcat, detector=detector)
            anchors = station.task.anchors(station, direction)
            if station.inspector is not None:
                station.inspector.SetAnchors(anchors.points_T)
            self._stations[key] = (station, anchors, {})
        return self._stations[key]

    def _background_model(self):
        if self._detector is None:
            if not self._detector_path:
                raise ValueError("trial runner: a condition with the detector needs options['detector_model']")
            self._detector = BackgroundModel.load(self._detector_path)
        return self._detector

    def __call__(self, condition, trial_index: int, seed: int, models, record_html: Optional[str]) -> TrialRecord:
        station, anchors, starts = self._station(condition.detector, condition.direction, record_html is not None)
        phases = list(condition.phases)
        key = tuple(phases)
        if key not in starts:
            starts[key] = station.task.start_configuration(station, phases, condition.direction, anchors)
        q_start = starts[key]
        q = self._scenario.sequencer
        planner = SequencePlanner(phases, {p: anchors.phases[p] for p in phases}, q_start, condition.learning,
                                  rng_seed=seed, max_attempts=q.max_moves,
                                  consecutive_next_failures=q.consecutive_next_failures, models=models,
                                  n_candidates=q.candidates)
        if station.inspector is not None:
            station.inspector.SetTrialInfo(condition=condition.key, trial=trial_index, seed=seed)
        run = run_sequence(station, planner, q_start, record_html=record_html, seed=seed,
                           realtime_rate=self._live["realtime_rate"] if self._live["meshcat"] is not None else 0.0)
        self.last_run = run  # the latest trial's physics and 500 Hz logs, for benchmarks (benchmarks/bench_trial.py)
        return TrialRecord.from_sequence_result(
            condition.key, trial_index, seed, run["result"], max_bend_deg=run["max_bend_deg"],
            sim_time_s=run["sim_time_s"], wall_time_s=run["wall_time_s"],
            extra=dict(reader_reason=run["reader_reason"], reader_attempts=run["reader_reasons"],
                       card_left_gap=run["card_left_gap"], timed_out=run["timed_out"],
                       # only when there were any, so that the records of every other trial stay as they were
                       **({"unplannable_moves": run["result"].unplannable_moves}
                          if run["result"].unplannable_moves else {})))


def make_runner(scenario_yaml: str, options: Optional[dict] = None) -> PhysicsTrialRunner:
    scenario = scenario_from_yaml(scenario_yaml, "handed to the trial runner")
    options = dict(options or {})
    # A detector model inside the run folder is stored relative to it, so the folder can be moved.
    folder = Path(options.pop(RUN_FOLDER_OPTION, "."))
    if options.get("detector_model"):
        options["detector_model"] = str(folder / options["detector_model"])
    return PhysicsTrialRunner(scenario, **options)
