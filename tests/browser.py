"""Real-browser harness for Drake Meshcat ``StaticHtml()`` replays.

Opens a replay file in Debian's chromium (``/usr/bin/chromium``, driven by PyPI playwright; no browser is
ever downloaded, so never run ``playwright install``), waits until the viewer has applied every recorded
command, and reads back what is in the three.js scene.

Naming, as Meshcat builds it: every Meshcat path segment becomes a named ``THREE.Group``, and the drawable
object (``Mesh``, light, camera, ...) is an unnamed child of the last group. So the replay of a
``MeshcatVisualizer`` showing body ``box`` of model instance ``thing_a`` contains the groups
``drake``, ``visualizer``, ``thing_a``, ``box``, ``thing_a``, ``box_visual`` (the geometry's scoped name
``thing_a::box_visual`` is split on ``::``), i.e. the path ``/drake/visualizer/thing_a/box/thing_a/box_visual``.
Meshcat's own defaults (``/Lights/...``, ``/Grid``, ``/Axes``, ``/Cameras/...``, ``/Background``) are
always present.

``SceneSnapshot.names`` holds the bare names (``"thing_a"``), ``SceneSnapshot.paths`` the joined paths of
every named object (``"/drake/visualizer/thing_a"``, ``"/drake/visualizer/thing_a/box"``, ...).
Names never contain ``/`` and paths always start with it, so ``scene_object_names`` returns their union
and one membership test accepts either form.

Every request that is not ``file:``, ``data:`` or ``blob:`` is aborted and recorded in
``SceneSnapshot.blocked_requests``: a replay that loads under that rule is self-contained.

Usage from a test::

    with MeshcatBrowser() as browser:
        snapshot = browser.load_scene("replay.html")
    assert "/drake/visualizer/thing_a" in snapshot.paths
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import pathlib
import tempfile

CHROMIUM_PATH = "/usr/bin/chromium"

# Flags measured to give headless WebGL (SwiftShader) and no background traffic on Debian's chromium.
CHROMIUM_ARGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
)

VIEWPORT = {"width": 1280, "height": 800}

INSTALL_HINT = (
    f"chromium not found at {CHROMIUM_PATH}: install Debian's package with "
    "`apt-get install chromium` (.ci/run does this). Do not run `playwright install`."
)

# StaticHtml() replays each recorded command as `fetch("data:application/octet-binary;base64,...")
# .then(...).then(buffer => viewer.handle_command_bytearray(...))`; counting these tells how many commands to
# wait for. (The bundled JavaScript also fetches a data: URL, for its wasm, so "fetch(\"data:" alone over-counts.)
_REPLAYED_COMMAND_MARKER = 'fetch("data:application/octet-binary;base64,'

_LOCAL_URL_SCHEMES = ("file:", "data:", "blob:")

# Runs before the page's own scripts. The page declares `var viewer = new MeshCat.Viewer(...)`; an accessor on
# window sees that assignment, so handle_command_bytearray is wrapped before any replayed command arrives.
_COUNT_COMMANDS_INIT_SCRIPT = """
(() => {
  window.__harness = {commands_done: 0, command_errors: []};
  let viewer_instance;
  Object.defineProperty(window, 'viewer', {
    configurable: true,
    get() { return viewer_instance; },
    set(v) {
      viewer_instance = v;
      const original = v.handle_command_bytearray.bind(v);
      v.handle_command_bytearray = (bytes) => {
        try {
          return original(bytes);
        } catch (e) {
          window.__harness.command_errors.push(String(e));
          throw e;
        } finally {
          window.__harness.commands_done += 1;
        }
      };
    },
  });
})();
"""

_SCENE_LOADED_PREDICATE = """
(expected) => typeof viewer !== 'undefined' && viewer.scene !== undefined
    && window.__harness.commands_done >= expected
    && viewer.scene.children.length > 0
"""

_COLLECT_SCENE_JS = """
() => {
  const names = [];
  const paths = [];
  viewer.scene.traverse((obj) => {
    if (obj === viewer.scene || !obj.name) return;
    names.push(obj.name);
    const parts = [];
    for (let x = obj; x && x !== viewer.scene; x = x.parent) parts.unshift(x.name);
    paths.push('/' + parts.join('/'));
  });
  return {names, paths};
}
"""

_TWO_ANIMATION_FRAMES_JS = (
    "() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))"
)


class ChromiumMissingError(RuntimeError):
    """Raised when /usr/bin/chromium is not installed."""


class NotAMeshcatReplayError(ValueError):
    """Raised when a file holds no Meshcat StaticHtml() replay commands."""


class SceneLoadTimeoutError(TimeoutError):
    """Raised when the viewer has not applied every replayed command in time."""


@dataclasses.dataclass(frozen=True)
class SceneSnapshot:
    """What the browser saw after the replay loaded.

    names: bare three.js object names (unnamed objects left out).
    paths: "/"-joined names from the scene root, one per named object (Meshcat paths).
    blocked_requests: URLs of non-local requests the page tried (and that were aborted).
    page_errors: uncaught JavaScript errors, as text.
    """

    names: frozenset[str]
    paths: frozenset[str]
    blocked_requests: tuple[str, ...]
    page_errors: tuple[str, ...]


def chromium_available() -> bool:
    """True if Debian's chromium is installed where the harness launches it from."""
    return os.access(CHROMIUM_PATH, os.X_OK)


def count_replayed_commands(html_text: str) -> int:
    """Number of Meshcat commands a StaticHtml() file replays on load."""
    return html_text.count(_REPLAYED_COMMAND_MARKER)


class MeshcatBrowser:
    """One headless chromium (fresh user-data dir) reused across pages; use as a context manager."""

    def __init__(self):
        self._playwright = None
        self._context = None
        self._user_data_dir = None

    def __enter__(self) -> MeshcatBrowser:
        if not chromium_available():
            raise ChromiumMissingError(INSTALL_HINT)
        # Imported here so that modules importing this one do not need playwright to collect.
        from playwright.sync_api import sync_playwright

        self._user_data_dir = tempfile.TemporaryDirectory(prefix="meshcat-chromium-")
        self._playwright = sync_playwright().start()
        try:
            self._context = self._playwright.chromium.launch_persistent_context(
                self._user_data_dir.name,
                executable_path=CHROMIUM_PATH,
                args=list(CHROMIUM_ARGS),
                headless=True,
                viewport=VIEWPORT,
            )
        except BaseException:
            self._close()
            raise
        return self

    def __exit__(self, *exc_info) -> None:
        self._close()

    def _close(self) -> None:
        if self._context is not None:
            self._context.close()
            self._context = None
        if self._playwright is not None:
            self._playwright.stop()
            self._playwright = None
        if self._user_data_dir is not None:
            self._user_data_dir.cleanup()
            self._user_data_dir = None

    def load_scene(self, html_path: str | os.PathLike, timeout_s: float = 30) -> SceneSnapshot:
        """Opens a StaticHtml() replay, waits until every command is applied, returns the scene contents."""
        page, blocked, errors = self._open_replay(html_path, timeout_s)
        try:
            collected = page.evaluate(_COLLECT_SCENE_JS)
        finally:
            page.close()
        return SceneSnapshot(
            names=frozenset(collected["names"]),
            paths=frozenset(collected["paths"]),
            blocked_requests=tuple(blocked),
            page_errors=tuple(errors),
        )

    def screenshot(self, html_path: str | os.PathLike, png_path: str | os.PathLike,
                   timeout_s: float = 30) -> None:
        """Writes a PNG of the replay's first rendered frames (for humans)."""
        page, _, _ = self._open_replay(html_path, timeout_s)
        try:
            page.evaluate(_TWO_ANIMATION_FRAMES_JS)
            page.screenshot(path=str(png_path))
        finally:
            page.close()

    @contextlib.contextmanager
    def open_replay(self, html_path: str | os.PathLike, timeout_s: float = 30):
        """The loaded replay's playwright page (every command applied), to query `viewer` in; closed after."""
        page, _, errors = self._open_replay(html_path, timeout_s)
        try:
            page.evaluate(_TWO_ANIMATION_FRAMES_JS)
            yield page
        finally:
            page.close()

    def _open_replay(self, html_path, timeout_s):
        if self._context is None:
            raise RuntimeError("MeshcatBrowser must be entered (`with MeshcatBrowser() as b:`) before use")
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be positive seconds, got {timeout_s!r}")
        path = pathlib.Path(html_path).resolve()
        if not path.is_file():
            raise FileNotFoundError(f"html_path: no such file {str(path)!r}")
        expected_commands = count_replayed_commands(path.read_text(encoding="utf-8", errors="replace"))
        if expected_commands == 0:
            raise NotAMeshcatReplayError(
                f"html_path: {str(path)!r} replays no Meshcat commands; expected the output of "
                "Meshcat.StaticHtml() (after PublishRecording() if a recording is wanted)")

        page = self._context.new_page()
        blocked: list[str] = []
        errors: list[str] = []

        def block_non_local(route):
            url = route.request.url
            if url.startswith(_LOCAL_URL_SCHEMES):
                route.continue_()
            else:
                blocked.append(url)
                route.abort()

        page.route("**/*", block_non_local)
        page.on("pageerror", lambda error: errors.append(str(error)))
        page.add_init_script(_COUNT_COMMANDS_INIT_SCRIPT)
        try:
            page.goto(path.as_uri(), timeout=timeout_s * 1000)
            self._wait_for_commands(page, expected_commands, timeout_s, errors)
        except BaseException:
            page.close()
            raise
        return page, blocked, errors

    @staticmethod
    def _wait_for_commands(page, expected_commands, timeout_s, errors):
        from playwright.sync_api import TimeoutError as PlaywrightTimeoutError

        try:
            page.wait_for_function(_SCENE_LOADED_PREDICATE, arg=expected_commands, timeout=timeout_s * 1000)
        except PlaywrightTimeoutError as e:
            done = page.evaluate("() => window.__harness && window.__harness.commands_done")
            raise SceneLoadTimeoutError(
                f"Meshcat applied {done} of {expected_commands} replayed commands within {timeout_s} s; "
                f"page errors: {errors or 'none'}") from e


def load_scene(html_path: str | os.PathLike, timeout_s: float = 30) -> SceneSnapshot:
    """One-shot MeshcatBrowser().load_scene (launches and closes chromium)."""
    with MeshcatBrowser() as browser:
        return browser.load_scene(html_path, timeout_s)


def scene_object_names(html_path: str | os.PathLike, timeout_s: float = 30) -> set[str]:
    """Bare names and "/"-joined paths of every named object in the replayed three.js scene (see module doc)."""
    snapshot = load_scene(html_path, timeout_s)
    return set(snapshot.names | snapshot.paths)


def screenshot(html_path: str | os.PathLike, png_path: str | os.PathLike, timeout_s: float = 30) -> None:
    """One-shot MeshcatBrowser().screenshot (launches and closes chromium)."""
    with MeshcatBrowser() as browser:
        browser.screenshot(html_path, png_path, timeout_s)
