#!/usr/bin/env python3
"""docs/key_lock.md's picture: the right key inserted and turned 90 deg in lock_1, lock_2 beside it, rendered
from a Meshcat StaticHtml in Debian's chromium (the tests' real-browser harness, tests/browser.py).

    python studies/key_lock/key_lock_screenshot.py --out docs/key_lock_open.png

Needs the test extras (playwright) and /usr/bin/chromium.
"""

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
from pydrake.geometry import StartMeshcat

from cardswipe_drake.station.build import build_station
from cardswipe_drake.tasks.key_lock.config import load_key_lock_scenario
from cardswipe_drake.tasks.key_lock.scripted import InsertTurn, run_insert_turn

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
from browser import screenshot  # noqa: E402  (the tests' real-browser harness)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="docs/key_lock_open.png", metavar="F.png")
    args = parser.parse_args()
    meshcat = StartMeshcat()
    station = build_station(load_key_lock_scenario("scenarios/key-lock.yaml"), meshcat=meshcat)
    result = run_insert_turn(station, InsertTurn(depth=station.scenario.key_lock.blank.blade_length, turn_deg=90.0))
    face = station.models.lock.X_WK.translation()
    meshcat.SetCameraPose(face + np.array([-0.11, 0.07, 0.05]), face + np.array([0.0, 0.025, -0.005]))
    html = Path(tempfile.mkdtemp(prefix="key-lock-shot-")) / "scene.html"
    html.write_text(meshcat.StaticHtml(), encoding="utf-8")
    screenshot(html, args.out)
    print(f"{args.out}: {result['reason']}, plug at {result['plug_angle_deg']:.1f} deg (scene: {html})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
