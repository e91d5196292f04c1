"""The destination map: stored joint-space destinations back to the card's edge on the reader's face."""

import numpy as np
import pytest

from cardswipe_drake.experiments.destinations import (DestinationMapError, load_destinations, move_outcome,
                                          plot_destination_map)
from cardswipe_drake.world.poses import card_pose_in_world, solve_card_pose
from cardswipe_drake.experiments.records import DB_FILENAME, TrialRecord, TrialStore
from cardswipe_drake.world.robot import WAM_HOME
from cardswipe_drake.scenario import load_scenario, with_station
from cardswipe_drake.station.build import build_station


@pytest.fixture(scope="module")
def station():
    return build_station(with_station(load_scenario(), contact_monitor=False))


def _move(index, kind, phase, q, **flags):
    move = dict(move_index=index, kind=kind, phase=phase, attempt_index=0, origin=list(WAM_HOME),
                destination=list(q), constrained=False, read=False, damaged=False, label=None)
    move.update(flags)
    return move


def test_destinations_come_back_where_the_ik_put_them_with_their_outcomes(station, tmp_path):
    r = station.scenario.reader
    exit_x = -(r.body_length / 2 + station.scenario.anchors.end_offset)
    # Four slide destinations at known card-edge points in R (m), each with a different outcome, plus a return
    # (which the map leaves out).
    targets = {"read": [exit_x, 0.0, 0.5e-3], "damaged": [exit_x, -11e-3, 2e-3],
               "stopped": [exit_x, 6e-3, 12e-3], "not read": [exit_x, 1e-3, -6e-3]}
    q = {name: solve_card_pose(station, card_pose_in_world(station, np.array(p)), WAM_HOME)
         for name, p in targets.items()}
    with TrialStore(tmp_path / DB_FILENAME) as store:
        for i, (name, flags) in enumerate([("read", dict(read=True, label=True)),
                                           ("damaged", dict(damaged=True, label=False)),
                                           ("stopped", dict(constrained=True, label=False)),
                                           ("not read", dict(label=False))]):
            moves = [_move(0, "phase", "slide", q[name], **flags)]
            if name == "stopped":
                moves.append(_move(1, "return", "slide", WAM_HOME))
            store.write_trial(TrialRecord(condition="exp1/neither", trial_index=i, seed=i, success=name == "read",
                                          read=name == "read", reason="read" if name == "read" else "not_read",
                                          damaged=name == "damaged", moves=moves))
        d = load_destinations(store, station, "exp1/neither")
        with pytest.raises(DestinationMapError, match="exp2/top-down"):
            load_destinations(store, station, "exp2/top-down")
    assert d.outcomes == ["read", "damaged", "stopped", "not read"]
    np.testing.assert_allclose(d.points_R, np.array(list(targets.values())), atol=2e-4)
    assert d.counts() == {"read": 1, "damaged": 1, "stopped": 1, "not read": 1}
    # Only the read one is within 1 mm of the gap's centre line, above the floor.
    assert d.fraction_in(1e-3, 0.0, 1e-3) == 0.25
    png = plot_destination_map([d, d], r, tmp_path / "map.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_outcome_labels_follow_the_first_matching_flag():
    base = dict(read=False, damaged=False, constrained=False)
    assert move_outcome({**base, "read": True, "damaged": True}) == "read"
    assert move_outcome({**base, "damaged": True, "constrained": True}) == "damaged"
    assert move_outcome({**base, "constrained": True}) == "stopped"
    assert move_outcome(base) == "not read"
    with pytest.raises(DestinationMapError, match="maps"):
        plot_destination_map([], load_scenario().reader, "unused.png")
