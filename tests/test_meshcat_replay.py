"""The station's Meshcat replay, rendered in a real headless browser (Debian's chromium via playwright)."""

import subprocess
import sys

from browser import MeshcatBrowser

from cardswipe_drake.scenario import load_scenario
from cardswipe_drake.runs.simulation import plan_motion, run_plan
from cardswipe_drake.station.build import build_station
from cardswipe_drake.station.visualization import start_meshcat


def test_recorded_swipe_shows_the_wam_the_card_and_the_reader(tmp_path):
    meshcat = start_meshcat()
    assert "localhost" in meshcat.web_url()
    station = build_station(load_scenario(), meshcat=meshcat)
    html = tmp_path / "swipe.html"
    run_plan(station, plan_motion(station, "slot-swipe"), record_html=str(html))
    with MeshcatBrowser() as browser:
        scene = browser.load_scene(html)
    assert not scene.blocked_requests, "the replay must be self-contained"
    for path in ("/drake/visual/wam7/wam_link4", "/drake/visual/barrett_hand/bhand_palm",
                 "/drake/visual/card/card_bottom", "/drake/visual/card_reader/reader_body",
                 "/drake/visual/fixture/board"):
        assert path in scene.paths, f"{path} missing from the rendered scene"
    assert "/drake/visual/some_other_model" not in scene.paths


def test_cli_record_writes_a_replay_the_browser_loads(tmp_path):
    html = tmp_path / "cli.html"
    subprocess.run([sys.executable, "-m", "cardswipe_drake.cli", "simulate", "--motion", "hold", "--duration",
                    "0.2", "--record", str(html), "--json"], check=True, capture_output=True)
    with MeshcatBrowser() as browser:
        scene = browser.load_scene(html)
    assert "/drake/visual/card/card_top" in scene.paths
