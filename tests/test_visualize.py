"""The replay scene (shades, stands and floor, trails, cameras), the replay page
in a real headless browser (controls, time, traces with a moving cursor), the
animation (size, frames, layouts), the plots' saturation, and the staging of
the extra files."""

import base64
import dataclasses
import io
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageSequence

from acrobot_drake import viz as visualize
from acrobot_drake.compare import main, run_comparison, write_results
from acrobot_drake.results.plots import controller_colour
from acrobot_drake.state import to_public
from acrobot_drake.viz import camera as viz_camera
from acrobot_drake.viz import replay as viz_replay

SHOWN = ("lqr", "mpc", "mpc_paper")
# Real processes, a browser, GIFs or long simulations: minutes on a busy machine.
slow = pytest.mark.slow


@pytest.fixture(scope="module")
def short_runs(scenario):
    """lqr, mpc and mpc_paper over 0.5 s (50 control steps)."""
    return run_comparison(scenario=dataclasses.replace(scenario, duration=0.5, controllers=list(SHOWN)))


@slow
def test_replay_states_hold_each_log_in_its_own_acrobot_unwrapped(paper_runs):
    # The passive acrobot falls and tumbles, so its logged (wrapped) angles jump
    # by 2 pi; the replay's must not, and must still equal the log mod 2 pi.
    trajectories = paper_runs.trajectories
    with tempfile.TemporaryDirectory() as folder:
        from pydrake.systems.framework import DiagramBuilder

        scene = visualize.build_replay_scene(
            DiagramBuilder(), controllers=list(trajectories), asset_folder=Path(folder)
        )
    times, states = visualize.replay_states(scene, trajectories)
    context = scene.plant.CreateDefaultContext()
    assert np.abs(np.diff(trajectories["passive"].x[:, 0])).max() > np.pi, "passive never wrapped: test is vacuous"
    for name, tr in trajectories.items():
        public = []
        for k in range(times.size):
            scene.plant.SetPositionsAndVelocities(context, states[:, k])
            public.append(to_public(scene.plant.GetPositionsAndVelocities(context, scene.instances[name])))
        public = np.array(public)
        logged = np.vstack([tr.x, tr.x_final])
        # Velocities are copied: exactly equal. Angles equal mod 2 pi to 1e-12 rad
        # (one subtraction of 2 pi k in double precision), with steps below pi.
        np.testing.assert_array_equal(public[:, [1, 3]], logged[:, [1, 3]])
        wrapped_difference = np.angle(np.exp(1j * (public[:, [0, 2]] - logged[:, [0, 2]])))
        assert np.abs(wrapped_difference).max() < 1e-12, name
        assert np.abs(np.diff(public[:, [0, 2]], axis=0)).max() < np.pi, name


@slow
@pytest.mark.parametrize("layout", ["row", "panel"])
def test_animation_has_the_stated_size_one_frame_per_step_of_1_over_fps_and_both_shades(layout, short_runs, tmp_path):
    path = tmp_path / "anim.gif"
    n = visualize.write_animation(short_runs.trajectories, path, fps=10.0, layout=layout, torque_limit=4.0)
    # 0.5 s at 10 fps: frames at t = 0, 0.1, ..., 0.5 -> 6 (counted independently).
    assert n == 6 == visualize.animation_frame_count(0.5, 10.0)
    with Image.open(path) as gif:
        size = gif.size
        frames = [frame.convert("RGB") for frame in ImageSequence.Iterator(gif)]
        durations = {frame.info.get("duration") for frame in ImageSequence.Iterator(gif)}
    assert size == (1280, 720) == visualize.ANIMATION_SIZE_PX  # the stated default: a 720p slide
    assert len(frames) == 6
    assert durations == {100}, durations  # ms per frame: plays in real time
    # Every controller's acrobot is drawn in both shades in the last frame,
    # below the legend's band (the top 8 % of the frame, 58 rows). The GIF
    # palette may shift colours by a few levels: 12 of 255 per channel. Link 1
    # (1 m) is a 7-pixel line about 50 (panel) to 90 (row) pixels long, about
    # 330 to 620 pixels of its shade: 200 is a fraction of it, and zero if a link is missing.
    last = np.asarray(frames[-1]).astype(int)[60:]
    for i, name in enumerate(SHOWN):
        for shade in visualize.link_shades(name, i):
            close = (np.abs(last - 255 * np.array(shade)).max(axis=2) < 12).sum()
            assert close > 200, f"{name}: {close} pixels of its shade {shade}"
    # The default run's frame count: 5 s at 20 fps -> 101, not 100 (t = 5 s included).
    assert visualize.animation_frame_count(5.0, 20.0) == 101


@slow
def test_the_panel_animation_moves_its_cursor_under_the_robots(short_runs, tmp_path):
    path = tmp_path / "panel.gif"
    visualize.write_animation(short_runs.trajectories, path, fps=10.0, layout="panel")
    with Image.open(path) as gif:
        frames = [np.asarray(frame.convert("RGB")).astype(int) for frame in ImageSequence.Iterator(gif)]
    # The cursor is pure-ish red (#d00000): in the lower third (the traces), its
    # mean column moves right from frame to frame (5 % of the width in 0.1 s of 0.5 s per trace panel).
    columns = []
    for frame in frames[1:]:
        lower = frame[480:]
        red = (lower[:, :, 0] > 180) & (lower[:, :, 1] < 60) & (lower[:, :, 2] < 60)
        assert red.sum() > 100
        columns.append(np.nonzero(red)[1].mean())
    assert all(b > a for a, b in zip(columns, columns[1:], strict=False)), columns


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--animation", "out.avi"], ".gif or .mp4"),
        (["--animation", "a.gif", "--animation-fps", "0"], "fps"),
        (["--animation", "a.gif", "--animation-layout", "grid"], "--animation-layout must be one of row, panel"),
        (["--animation", "a.gif", "--animation-size", "big"], "--animation-size must be WxH"),
        (["--animation", "a.gif", "--animation-size", "100x100"], "at least 320x180"),
        (["--animation", "a.gif", "--animation-size", "1281x720"], "even"),
    ],
)
def test_bad_animation_options_exit_2_and_write_nothing(args, fragment, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err
    assert not out.exists()


@slow
def test_mp4_without_ffmpeg_is_refused_before_anything_runs(tmp_path, capsys):
    from matplotlib import animation

    if animation.writers.is_available("ffmpeg"):
        pytest.skip("ffmpeg is on PATH here: MP4 is allowed")
    out = tmp_path / "out"
    assert main(["--out", str(out), "--animation", str(tmp_path / "a.mp4")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ffmpeg" in err[0], err
    assert not out.exists() and not (tmp_path / "a.mp4").exists()


@slow
def test_a_failing_extra_file_leaves_nothing_written(short_runs, tmp_path):
    out = tmp_path / "out"

    def fail(path):
        path.write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        write_results(short_runs, out, plots=False, extras={out / "replay.html": fail})
    # No folder, and no staging debris beside where it would be.
    assert not out.exists() and list(tmp_path.iterdir()) == [], list(tmp_path.iterdir())


# --- the replay page in headless chromium ---------------------------------


def _browser():
    """(chromium, chromedriver) paths, or skip saying why."""
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (pip install -e '.[test]')")
    chromium = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    driver = shutil.which("chromedriver")
    if not (chromium and driver):
        reason = (
            "no chromium/chromedriver on PATH (.ci/run installs Debian's: apt-get install chromium chromium-driver)"
        )
        print(f"SKIPPED: {reason}", file=sys.stderr)
        pytest.skip(reason)
    return webdriver, chromium, driver


def _colour_pixels(image: np.ndarray, rgb: tuple[float, float, float], tolerance: int) -> np.ndarray:
    """Mask of the pixels within ``tolerance`` levels (each channel) of ``rgb``."""
    return np.abs(image - 255 * np.asarray(rgb)).max(axis=2) < tolerance


def _chrome(webdriver, chromium, driver_path, tmp_path, window="1280,900"):
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for flag in (
        "--headless=new",
        "--no-sandbox",  # CI runs as root
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        # WebGL on the CPU: the page's canvas is WebGL, and headless has no GPU.
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        f"--window-size={window}",
        f"--user-data-dir={tmp_path / 'profile'}",
        # No name resolves: the page must play without any network.
        "--host-resolver-rules=MAP * ~NOTFOUND",
    ):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(driver_path), options=options)


def _shot(browser) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(browser.get_screenshot_as_png())).convert("RGB")).astype(int)


_STATE_JS = """
const a = viewer.animator, c = document.querySelector('#acrobot-traces line.cursor').getBoundingClientRect();
return {time: a.time, playing: a.playing, cursor: c.left + c.width / 2,
        readout: document.getElementById('acrobot-time').textContent};
"""

# Each link's three.js materials (Meshcat's paths: /drake/visualizer/<name>/acrobot/<link>),
# and whether the link's origin projects inside the camera's view.
_LINKS_JS = """
const out = {};
for (const [name, link] of arguments[0]) {
  const node = viewer.scene_tree.find(['drake', 'visualizer', name, 'acrobot', link]);
  const colours = [];
  node.object.traverse(o => { if (o.isMesh) colours.push(o.material.color.getHexString()); });
  const p = new MeshCat.THREE.Vector3(); node.object.getWorldPosition(p); p.project(viewer.camera);
  out[name + '/' + link] = {colours: colours, inside: Math.abs(p.x) < 1 && Math.abs(p.y) < 1 && p.z < 1};
}
return out;
"""


def _hue_pixels(image: np.ndarray, rgb) -> np.ndarray:
    """Mask of the clearly coloured pixels (HSV saturation > 0.35, value > 0.15)
    within 0.04 of the hue of ``rgb``: lighting changes a link's brightness and
    saturation, not its hue; the background, floor and stands are near grey."""
    import colorsys

    hsv = np.asarray(Image.fromarray(image.astype(np.uint8)).convert("HSV")).astype(float) / 255.0
    hue = colorsys.rgb_to_hsv(*rgb)[0]
    distance = np.abs(hsv[:, :, 0] - hue)
    distance = np.minimum(distance, 1.0 - distance)
    return (distance < 0.04) & (hsv[:, :, 1] > 0.35) & (hsv[:, :, 2] > 0.15)


@slow
def test_replay_page_plays_offline_with_controls_time_and_a_moving_trace_cursor(paper_runs, tmp_path):
    # lqr, mpc, mpc_paper balance; passive falls and swings hanging: every pose.
    webdriver, chromium, driver_path = _browser()
    trajectories = paper_runs.trajectories
    names = list(trajectories)
    page = tmp_path / "replay.html"
    page.write_text(visualize.replay_html(trajectories))
    # Self-contained: every Meshcat command is inlined, the animation among them.
    commands = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", page.read_text())
    assert any(b"set_animation" in base64.b64decode(c) for c in commands), "no recording in the page"

    browser = _chrome(webdriver, chromium, driver_path, tmp_path)
    try:
        browser.get(page.as_uri())
        # The 3-D view only (the trace panel beside it has every colour too).
        pane = int(browser.execute_script("return document.getElementById('meshcat-pane').offsetWidth"))
        # Poll (bounded) until the WebGL canvas shows every controller's colour
        # (its plate and links); a blank or grey canvas never does. 60 s is generous for software GL.
        deadline = time.monotonic() + 60.0
        coloured = [name for name in names if name != "passive"]  # passive is grey, like the background
        while True:
            image = _shot(browser)[:, :pane]
            masks = {name: _hue_pixels(image, controller_colour(name, names.index(name))) for name in coloured}
            if all(m.sum() > 100 for m in masks.values()) or time.monotonic() > deadline:
                break
            time.sleep(0.5)
        first = _shot(browser)
        (Path(tmp_path) / "opened.png").write_bytes(browser.get_screenshot_as_png())
        # Visible without clicking: the play button, the restart button, the
        # slider and the time readout are displayed, inside the window, and on top.
        width, height = browser.execute_script("return [window.innerWidth, window.innerHeight]")
        for element_id in ("acrobot-play", "acrobot-restart", "acrobot-slider", "acrobot-time"):
            element = browser.find_element("id", element_id)
            rect = browser.execute_script(
                "const r = arguments[0].getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom];", element
            )
            assert element.is_displayed() and rect[0] >= 0 and rect[1] >= 0, (element_id, rect)
            assert rect[2] <= width and rect[3] <= height, (element_id, rect, width, height)
            on_top = browser.execute_script(
                "const r = arguments[0].getBoundingClientRect();"
                "return document.elementFromPoint((r.left + r.right) / 2, (r.top + r.bottom) / 2) === arguments[0];",
                element,
            )
            assert on_top, element_id
        readout = browser.find_element("id", "acrobot-time").text
        assert re.fullmatch(r"t = \d+\.\d\d s / 5\.00 s", readout), readout  # 500 steps of 0.01 s
        links = browser.execute_script(_LINKS_JS, [[n, link] for n in names for link in ("link1", "link2")])

        # The cursor follows the replay: restart slowed to a tenth (the software
        # renderer is slow, and selenium waits for its frames), pause with the
        # page's button, look; play on, pause, look again.
        browser.execute_script("const a = viewer.animator; a.mixer.timeScale = 0.1; a.reset(); a.play();")
        time.sleep(1.0)
        browser.find_element("id", "acrobot-play").click()
        time.sleep(0.3)  # a few frames for the cursor and the readout to catch up
        a_state, a_image = browser.execute_script(_STATE_JS), _shot(browser)
        browser.find_element("id", "acrobot-play").click()
        time.sleep(2.0)
        browser.find_element("id", "acrobot-play").click()
        time.sleep(0.3)
        b_state, b_image = browser.execute_script(_STATE_JS), _shot(browser)
        plots = browser.execute_script(
            "const s = document.querySelectorAll('#acrobot-traces svg.trace');"
            "const f = s[0].getBoundingClientRect(), l = s[s.length - 1].getBoundingClientRect();"
            "return [f.left, f.top, l.right, l.bottom];"
        )
        log = browser.get_log("browser")
    finally:
        browser.quit()
    for label, picture in (("paused_a", a_image), ("paused_b", b_image)):
        Image.fromarray(picture.astype(np.uint8)).save(tmp_path / f"{label}.png")
    print(f"screenshots: {tmp_path}/opened.png, paused_a.png, paused_b.png")
    errors = [entry for entry in log if entry["level"] == "SEVERE"]
    assert not errors, f"script errors: {errors}"
    # Every controller's two shades are on its links in the page's scene, and
    # every link is inside the view.
    for i, name in enumerate(names):
        for link, shade in zip(("link1", "link2"), visualize.link_shades(name, i), strict=True):
            entry = links[f"{name}/{link}"]
            found = [np.array([int(h[k : k + 2], 16) for k in (0, 2, 4)]) for h in entry["colours"]]
            # three.js keeps colours in linear light, converted back to sRGB here: 2 of 255 levels of rounding.
            assert any(np.abs(f - 255 * np.array(shade)).max() <= 2 for f in found), (name, link, shade, entry)
            assert entry["inside"], (name, link)
    # The 3-D view shows each controller's hue, in order along the row (the
    # camera shows +y left to right). A link is a few pixels wide and a few
    # hundred long here: 100 pixels is a fraction of one, and far above the
    # zero a blank canvas gives. tab:pink's hue is in nothing of the page.
    counts = {name: int(m.sum()) for name, m in masks.items()}
    assert all(c > 100 for c in counts.values()), counts
    assert _hue_pixels(first, controller_colour("unknown", 3)).sum() == 0
    columns = [np.nonzero(masks[name])[1].mean() for name in coloured]
    assert columns == sorted(columns), dict(zip(coloured, columns, strict=True))
    # Paused by the page's button at two times before the end, at least 0.1 s
    # of simulated time apart (2 s of wall time at a tenth).
    assert not a_state["playing"] and not b_state["playing"], (a_state, b_state)
    assert a_state["time"] + 0.1 < b_state["time"] < 5.0, (a_state, b_state)
    assert b_state["readout"].startswith(f"t = {b_state['time']:.2f} s"), b_state
    # The cursor moved by the time elapsed (360 pixels for 5 s; 2 pixels of
    # rounding and line width).
    moved = b_state["cursor"] - a_state["cursor"]
    assert abs(moved - 360 * (b_state["time"] - a_state["time"]) / 5.0) < 2.0, (moved, a_state, b_state)
    # The trace panel's plots differ between the two screenshots exactly where the cursor was and is.
    left, top, right, bottom = (int(round(v)) for v in plots)
    changed = np.abs(a_image[top:bottom, left:right] - b_image[top:bottom, left:right]).max(axis=2) > 30
    changed_columns = np.nonzero(changed.any(axis=0))[0] + left
    assert changed_columns.size, "the trace panel did not change"
    near = np.minimum(np.abs(changed_columns - a_state["cursor"]), np.abs(changed_columns - b_state["cursor"]))
    assert near.max() <= 3, sorted(set(changed_columns[near > 3].tolist()))
    for x in (a_state["cursor"], b_state["cursor"]):
        assert np.abs(changed_columns - x).min() <= 1, x


@slow
def test_meldis_and_meshcat_with_nobody_watching_change_nothing_in_the_results(tmp_path, monkeypatch, capsys):
    # No Meldis listens on this private LCM URL (a free UDP port); no browser
    # opens the Meshcat page. The run must succeed, print where to look and the
    # legend, write the replay page, and log exactly what a plain run logs.
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setenv("LCM_DEFAULT_URL", f"udpm://239.255.76.67:{port}?ttl=0")
    common = ["--duration", "0.3", "--no-plots"]
    assert main(["--out", str(tmp_path / "plain"), *common]) == 0
    capsys.readouterr()
    assert main(["--out", str(tmp_path / "watched"), *common, "--meldis", "--meshcat"]) == 0
    captured = capsys.readouterr()
    assert re.search(r"Meshcat: open http://\S+:\d+", captured.err), captured.err
    assert f"replaying in real time to Meldis on udpm://239.255.76.67:{port}" in captured.err
    for i, name in enumerate(SHOWN):
        r, g, b = (round(255 * c) for c in controller_colour(name, i))
        assert f"{name}: colour #{r:02x}{g:02x}{b:02x}" in captured.out
    watched = {p.name for p in (tmp_path / "watched").iterdir()}
    assert watched == {p.name for p in (tmp_path / "plain").iterdir()} | {"replay.html"}
    for name in SHOWN:
        plain = (tmp_path / "plain" / f"{name}.csv").read_bytes()
        assert (tmp_path / "watched" / f"{name}.csv").read_bytes() == plain, name


@slow
def test_live_meshcat_holds_every_controllers_links_and_name_plate(short_runs):
    from pydrake.geometry import Meshcat

    meshcat = Meshcat()
    visualize.show_in_meshcat(short_runs.trajectories, meshcat=meshcat, realtime_rate=0.0)
    for name in SHOWN:
        for link in ("base", "link1", "link2"):
            assert meshcat.HasPath(f"/drake/visualizer/{name}/acrobot/{link}"), (name, link)
        assert meshcat.HasPath(f"/drake/visualizer/{name}_name_plate"), name


# --- the scene: floor clearance, shades, framing ----------------------------


def _push_lqr():
    from acrobot_drake.scenario import load_scenario

    return dataclasses.replace(load_scenario("push"), controllers=["lqr"])


@pytest.fixture(scope="module")
def hanging_runs(scenario):
    """From q1 = 3.0 rad (near hanging): lqr (unlimited) runs away and is stopped
    at 0.1 s, passive swings hanging for 2 s."""
    sc = dataclasses.replace(scenario, x0=[3.0, 0.0, 0.0, 0.0], duration=2.0, controllers=["lqr", "passive"])
    return run_comparison(scenario=sc)


def _replay(trajectories, folder, **kwargs):
    return visualize.build_replay(trajectories, asset_folder=Path(folder), **kwargs)


def _lowest_z(shape, X_WG) -> float | None:
    """The lowest world z of a shape posed at X_WG, m (None for meshes)."""
    from pydrake.geometry import Box, Cylinder, Sphere

    z = X_WG.translation()[2]
    if isinstance(shape, Sphere):
        return z - shape.radius()
    if isinstance(shape, Cylinder):
        axis_z = abs(X_WG.rotation().matrix()[2, 2])
        return z - axis_z * shape.length() / 2 - shape.radius() * np.sqrt(max(0.0, 1 - axis_z**2))
    if isinstance(shape, Box):
        half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
        corners = np.array(np.meshgrid(*[(-h, h) for h in half])).reshape(3, -1).T
        return float(min((X_WG.rotation().matrix() @ c)[2] for c in corners) + z)
    return None


def test_a_hanging_acrobots_lowest_point_is_above_the_floor_in_the_scene_geometry(hanging_runs, urdf_parameters):
    import xml.etree.ElementTree as ET

    from acrobot_drake.plant import model_file

    # The reach, from the URDF's XML (not through the package): L1 + link 2's cylinder.
    root = ET.parse(model_file()).getroot()
    reach = urdf_parameters["L1"] + float(root.find("./link[@name='link2']/visual/geometry/cylinder").get("length"))
    with tempfile.TemporaryDirectory() as folder:
        replay = _replay(hanging_runs.trajectories, folder)
        diagram = replay.simulator.get_system()
        context = diagram.CreateDefaultContext()
        scene_graph = replay.scene.scene_graph
        lowest_moving, floor_top = np.inf, None
        for t in replay.times[::5]:
            context.SetTime(float(t))
            query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
            inspector = query.inspector()
            for gid in inspector.GetAllGeometryIds():
                frame = inspector.GetName(inspector.GetFrameId(gid))
                z = _lowest_z(inspector.GetShape(gid), query.GetPoseInWorld(gid))
                if inspector.GetName(gid).endswith("floor"):
                    top = query.GetPoseInWorld(gid).translation()[2] + inspector.GetShape(gid).height() / 2
                    floor_top = top
                elif z is not None and ("::acrobot::" in frame or "::trail::" in frame):
                    lowest_moving = min(lowest_moving, z)
    assert floor_top is not None, "no floor in the scene"
    # Strict: nothing that moves (links, joint markers, trail beads) ever reaches the floor.
    assert lowest_moving > floor_top, (lowest_moving, floor_top)
    # Not vacuous: the passive acrobot does hang (its lowest point within 2 % of
    # the reach below the pivot, which is at z = 0).
    assert lowest_moving < -0.98 * reach, lowest_moving
    # And the floor is not absurdly low: within 0.5 m of the hanging tip.
    assert floor_top > -reach - 0.5, floor_top


def test_links_take_two_shades_of_the_controllers_colour_and_the_joints_are_marked(hanging_runs):
    from pydrake.geometry import Cylinder, Role, Sphere

    with tempfile.TemporaryDirectory() as folder:
        replay = _replay(hanging_runs.trajectories, folder)
    scene, inspector = replay.scene, replay.scene.scene_graph.model_inspector()
    for i, name in enumerate(hanging_runs.trajectories):
        base = np.array(controller_colour(name, i))
        colours = {}
        for link in ("link1", "link2"):
            body = scene.plant.GetBodyByName(link, scene.instances[name])
            frame_id = scene.plant.GetBodyFrameIdOrThrow(body.index())
            for gid in inspector.GetGeometries(frame_id, Role.kIllustration):  # what the viewers draw
                rgba = inspector.GetIllustrationProperties(gid).GetProperty("phong", "diffuse")
                colours.setdefault((link, type(inspector.GetShape(gid)).__name__), []).append(
                    np.array([rgba.r(), rgba.g(), rgba.b()])
                )
        (dark,) = colours[("link1", Cylinder.__name__)]
        (light,) = colours[("link2", Cylinder.__name__)]
        # Shades of one colour: the dark one is the colour scaled down (same
        # direction in RGB), the light one the colour moved toward white; 1e-12
        # is double rounding.
        scale = dark @ base / (base @ base)
        np.testing.assert_allclose(dark, scale * base, atol=1e-12)
        assert 0.4 < scale < 0.8, scale
        toward_white = (light - base) / (1 - base)
        np.testing.assert_allclose(toward_white, toward_white[0], atol=1e-12)
        assert 0.3 < toward_white[0] < 0.6
        # Two joint markers (shoulder, elbow) on link 1, neither in a link's shade.
        assert len(colours[("link1", Sphere.__name__)]) == 2, colours.keys()


def _camera_basis(position, target):
    forward = (target - position) / np.linalg.norm(target - position)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return forward, right, np.cross(right, forward)


@pytest.mark.parametrize("case", ["upright", "hanging", "fallen"])
def test_the_camera_keeps_every_acrobot_in_view_over_the_whole_replay(case, request, tmp_path):
    if case == "fallen":
        trajectories = run_comparison(scenario=_push_lqr()).trajectories
    else:
        trajectories = request.getfixturevalue("short_runs" if case == "upright" else "hanging_runs").trajectories
    aspect = viz_replay.PAGE_ASPECT
    replay = _replay(trajectories, tmp_path, aspect=aspect)
    position, target = replay.camera
    forward, right, up = _camera_basis(position, target)
    tan_v = np.tan(np.radians(75.0) / 2)  # Meshcat's default camera: 75 degrees vertical
    plant, context = replay.scene.plant, replay.scene.plant.CreateDefaultContext()
    extremes = []
    for k in range(replay.states.shape[1]):  # every sample, not only those the camera was chosen from
        plant.SetPositionsAndVelocities(context, replay.states[:, k])
        for instance in replay.scene.instances.values():
            for link in ("link1", "link2"):
                X = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName(link, instance))
                for z in (0.0, 1.0, 2.0) if link == "link2" else (0.0, 1.0):
                    c = X.multiply([0.0, 0.0, z]) - position
                    depth = c @ forward
                    extremes.append(max(abs(c @ right) / (aspect * tan_v), abs(c @ up) / tan_v) / depth)
    # Every point of every link inside the view (normalised coordinate < 1),
    # and the view not wastefully wide: some point beyond 40 % of the half-view.
    assert max(extremes) < 1.0, max(extremes)
    assert max(extremes) > 0.4, max(extremes)


def test_the_shipped_meldis_camera_file_is_the_one_the_scene_gives():
    from pydrake.common.yaml import yaml_load_typed
    from pydrake.geometry import MeshcatParams

    text = visualize.meldis_camera_file().read_text()
    assert text == viz_camera.meldis_params_yaml(), "regenerate: python -m acrobot_drake.viz.camera"
    params = yaml_load_typed(schema=MeshcatParams, data=text)
    props = {p.path: p.value for p in params.initial_properties}
    # The floor grid sits on the replay's floor (a hair above the slab, 1e-3 m rounding).
    assert abs(props["/Grid"][2] - visualize.floor_z()) < 3e-3
    # The camera (Meshcat's y-up frame [x, z, -y]) keeps the worst-case box in view from the origin.
    x, z, minus_y = props["/Cameras/default/rotated/<object>"]
    position = np.array([x, -minus_y, z])
    forward, right, up = _camera_basis(position, np.zeros(3))
    lo, hi = viz_camera.reach_box(3)
    tan_v = np.tan(np.radians(75.0) / 2)
    for corner in np.array(np.meshgrid(*zip(lo, hi, strict=True))).reshape(3, -1).T:
        c = corner - position
        assert abs(c @ up) / (c @ forward) < tan_v and abs(c @ right) / (c @ forward) < 1.6 * tan_v, corner


# --- the page's traces and the plots' saturation (no browser) ---------------


def _fake(name, n, **signals):
    from acrobot_drake.loop import Trajectory

    t = 0.01 * np.arange(n)
    return Trajectory(
        controller=name,
        t=t,
        x=np.zeros((n, 4)),
        u=np.zeros(n),
        x_final=np.zeros(4),
        signals={"solve_time": np.full(n, 1e-4), **signals},
    )


def test_the_page_shows_every_extra_per_step_signal_a_controller_logs_and_hides_empty_ones():
    from acrobot_drake.viz import page

    n = 20
    mode = np.r_[np.zeros(10), np.ones(10)]
    trajectories = {
        "a": _fake("a", n, fallback=np.zeros(n), mode=mode, x_hat=np.zeros((n, 4))),
        "b": _fake("b", n, fallback=np.zeros(n)),
    }
    # A mode logged by one controller shows; a fallback never used, the
    # wall-clock solve time and a multi-column estimate do not.
    assert page.extra_signals(trajectories) == ["mode"]
    trajectories["b"].signals["fallback"][3] = 1.0
    assert page.extra_signals(trajectories) == ["fallback", "mode"]
    html = page.decorate("<html><body></body></html>", trajectories, end_time=0.2, torque_limit=4.0)
    found = re.findall(r'<svg class="trace" data-signal="([^"]+)"', html)
    assert found == ["q1", "q2", "u", "fallback", "mode"], found
    assert html.index("acrobot-bar") < html.index("</body>")
    assert "limit ±4" in html


def test_saturated_intervals_cover_exactly_the_steps_the_metrics_count_at_the_limit(paper_runs):
    from acrobot_drake.results.metrics import torque_limit_fraction
    from acrobot_drake.results.plots import saturated_intervals

    dt = 0.01
    t = dt * np.arange(8)
    u = np.array([0.0, 4.0, -4.0, 3.9, 4.0, 4.0, 1.0, -4.0])
    # Hand-counted: steps 1-2, 4-5 and 7 sit on |u| = 4 (3.9 does not); 1e-12 s is rounding of k dt.
    expected = [(0.01, 0.03), (0.04, 0.06), (0.07, 0.08)]
    np.testing.assert_allclose(saturated_intervals(t, u, 4.0), expected, atol=1e-12)
    assert saturated_intervals(t, u, np.inf) == []
    # On a real log at an imposed limit: the intervals' total length is the
    # metrics' fraction of steps at the limit times the run (1e-9 s rounding).
    tr = paper_runs.trajectories["mpc_paper"]
    limit = 0.5 * np.abs(tr.u).max()
    total = sum(b - a for a, b in saturated_intervals(tr.t, tr.u, limit))
    assert total > 0.0
    assert abs(total - torque_limit_fraction(tr.u, limit) * tr.t.size * dt) < 1e-9
