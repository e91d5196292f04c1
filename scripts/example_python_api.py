"""The library behind the CLI, from Python: build the station, simulate a motion, swipe a card.

    python scripts/example_python_api.py
"""

from cardswipe_drake.scenario import load_scenario
from cardswipe_drake.runs.simulation import SwipeRequest, plan_motion, run_plan
from cardswipe_drake.station.build import build_station
from cardswipe_drake.runs.swipe import swipe


def main():
    scenario = load_scenario(None, ["reader.gap=0.0014"])  # the default scenario, one override, validated
    station = build_station(scenario)
    summary = run_plan(station, plan_motion(station, "press-wall"))
    print(f"press-wall: peak contact {summary['peak_contact_force_n']:.1f} N, "
          f"bend {summary['max_bend_deg']['height']:.1f} deg, real-time factor {summary['realtime_factor']:.2f}")
    result = swipe(build_station(scenario), SwipeRequest(direction="up"))
    print(f"bottom-up swipe: read={result['read']} message={result['message']} reason={result['reason']}")
    measured = station.diagram.GetOutputPort("measured_torque")
    print(f"the diagram exports {measured.size()}-vector {measured.get_name()!r} and "
          f"{station.diagram.num_output_ports()} output ports in all")


if __name__ == "__main__":
    main()
