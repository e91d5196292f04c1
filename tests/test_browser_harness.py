"""The real-browser harness (tests/browser.py) against a real Drake Meshcat replay.

A two-box MultibodyPlant is recorded through MeshcatVisualizer, written with StaticHtml(), and opened in
Debian's chromium. These tests fail (never skip) without /usr/bin/chromium: CI installs it.
"""

import matplotlib.image
import numpy as np
import pytest
from pydrake.geometry import Box, Meshcat, MeshcatParams, MeshcatVisualizer
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from browser import (
    INSTALL_HINT,
    MeshcatBrowser,
    NotAMeshcatReplayError,
    chromium_available,
    scene_object_names,
)

pytestmark = pytest.mark.browser

MODEL_NAMES = ("thing_a", "thing_b")
BOX_RGBA = [0.8, 0.1, 0.1, 1.0]
OFFLINE_PROBE_URL = "https://example.invalid/offline-probe.png"


def _record_two_box_replay(html_path):
    # Bound to localhost: StartMeshcat() (= Meshcat() off Deepnote) listens on every interface.
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.002)
    for offset_x, model_name in zip((0.0, 0.3), MODEL_NAMES):
        model = plant.AddModelInstance(model_name)
        body = plant.AddRigidBody("box", model, SpatialInertia.SolidBoxWithMass(1.0, 0.1, 0.1, 0.1))
        plant.RegisterVisualGeometry(
            body, RigidTransform([offset_x, 0.0, 0.0]), Box(0.1, 0.1, 0.1), "box_visual", BOX_RGBA)
    plant.Finalize()
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    simulator = Simulator(builder.Build())
    visualizer.StartRecording()
    simulator.AdvanceTo(0.1)
    visualizer.StopRecording()
    visualizer.PublishRecording()
    html_path.write_text(meshcat.StaticHtml(), encoding="utf-8")
    return html_path


def _require_chromium():
    if not chromium_available():
        pytest.fail(INSTALL_HINT, pytrace=False)


@pytest.fixture(scope="module")
def replay_html(tmp_path_factory):
    return _record_two_box_replay(tmp_path_factory.mktemp("meshcat") / "two_boxes.html")


@pytest.fixture(scope="module")
def browser():
    _require_chromium()
    with MeshcatBrowser() as session:
        yield session


@pytest.fixture(scope="module")
def snapshot(browser, replay_html):
    return browser.load_scene(replay_html)


def test_chromium_is_installed():
    _require_chromium()


def test_scene_object_names_sees_both_models(replay_html):
    _require_chromium()
    seen = scene_object_names(str(replay_html))
    for model_name in MODEL_NAMES:
        assert model_name in seen
        assert f"/drake/visualizer/{model_name}" in seen


def test_name_not_in_scene_is_not_found(snapshot):
    assert "thing_c" not in snapshot.names
    assert "/drake/visualizer/thing_c" not in snapshot.paths
    # Meshcat's default lights prove the traversal reached more than the root.
    assert "/Lights" in snapshot.paths


def test_each_model_has_its_body_and_geometry(snapshot):
    for model_name in MODEL_NAMES:
        body_path = f"/drake/visualizer/{model_name}/box"
        assert body_path in snapshot.paths
        assert any(p.startswith(body_path + "/") and p.endswith("/box_visual") for p in snapshot.paths)


def test_replay_loads_with_network_blocked_and_requests_nothing(snapshot):
    assert snapshot.blocked_requests == ()
    assert snapshot.page_errors == ()
    assert {"thing_a", "thing_b"} <= snapshot.names


def test_network_block_catches_a_remote_fetch(browser, replay_html, tmp_path):
    # Control for the test above: without this, "nothing blocked" could mean "nothing intercepted".
    probed = tmp_path / "probed.html"
    probed.write_text(
        replay_html.read_text(encoding="utf-8").replace(
            "</body>", f'<img src="{OFFLINE_PROBE_URL}"></body>', 1),
        encoding="utf-8")
    probed_snapshot = browser.load_scene(probed)
    assert OFFLINE_PROBE_URL in probed_snapshot.blocked_requests
    assert {"thing_a", "thing_b"} <= probed_snapshot.names


def test_screenshot_renders_the_red_boxes(browser, replay_html, tmp_path):
    png_path = tmp_path / "two_boxes.png"
    browser.screenshot(replay_html, png_path)
    rgb = matplotlib.image.imread(png_path)[..., :3]
    # The viewer's background and grid are grey; only the boxes are strongly red.
    red = (rgb[..., 0] > 0.5) & (rgb[..., 1] < 0.25) & (rgb[..., 2] < 0.25)
    assert np.count_nonzero(red) > 100


def test_non_replay_html_is_rejected(browser, tmp_path):
    plain = tmp_path / "plain.html"
    plain.write_text("<html><body>no meshcat here</body></html>", encoding="utf-8")
    with pytest.raises(NotAMeshcatReplayError, match="html_path"):
        browser.load_scene(plain)
