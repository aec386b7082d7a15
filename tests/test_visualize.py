"""The replay scene, the replay page in a real headless browser, the animation,
and the staging of the extra files."""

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

# Real processes, a browser or the whole benchmark: minutes on a busy machine.
pytestmark = pytest.mark.slow

SHOWN = ("lqr", "mpc", "mpc_paper")


@pytest.fixture(scope="module")
def short_runs(scenario):
    """lqr, mpc and mpc_paper over 0.5 s (50 control steps)."""
    return run_comparison(scenario=dataclasses.replace(scenario, duration=0.5, controllers=list(SHOWN)))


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


def test_animation_has_one_frame_per_step_of_1_over_fps(short_runs, tmp_path):
    path = tmp_path / "anim.gif"
    n = visualize.write_animation(short_runs.trajectories, path, fps=10.0)
    # 0.5 s at 10 fps: frames at t = 0, 0.1, ..., 0.5 -> 6 (counted independently).
    assert n == 6 == visualize.animation_frame_count(0.5, 10.0)
    with Image.open(path) as gif:
        frames = [frame.convert("RGB") for frame in ImageSequence.Iterator(gif)]
        durations = {frame.info.get("duration") for frame in ImageSequence.Iterator(gif)}
    assert len(frames) == 6
    assert durations == {100}, durations  # ms per frame: plays in real time
    # Every controller's acrobot is drawn in its colour in the last frame. The
    # GIF palette may shift colours by a few levels: 12 of 255 per channel.
    last = np.asarray(frames[-1]).astype(int)
    for i, name in enumerate(SHOWN):
        close = (np.abs(last - 255 * np.array(controller_colour(name, i))).max(axis=2) < 12).sum()
        assert close > 100, f"{name}: {close} pixels of its colour"
    # The default run's frame count: 5 s at 20 fps -> 101, not 100 (t = 5 s included).
    assert visualize.animation_frame_count(5.0, 20.0) == 101


@pytest.mark.parametrize(
    ("args", "fragment"),
    [(["--animation", "out.avi"], ".gif or .mp4"), (["--animation", "a.gif", "--animation-fps", "0"], "fps")],
)
def test_bad_animation_options_exit_2_and_write_nothing(args, fragment, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err
    assert not out.exists()


def test_mp4_without_ffmpeg_is_refused_before_anything_runs(tmp_path, capsys):
    from matplotlib import animation

    if animation.writers.is_available("ffmpeg"):
        pytest.skip("ffmpeg is on PATH here: MP4 is allowed")
    out = tmp_path / "out"
    assert main(["--out", str(out), "--animation", str(tmp_path / "a.mp4")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ffmpeg" in err[0], err
    assert not out.exists() and not (tmp_path / "a.mp4").exists()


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


def test_replay_page_plays_offline_in_headless_chromium(short_runs, tmp_path):
    webdriver, chromium, driver_path = _browser()
    from selenium.webdriver.chrome.service import Service

    page = tmp_path / "replay.html"
    page.write_text(visualize.replay_html(short_runs.trajectories))
    # Self-contained: every Meshcat command is inlined, the animation among them.
    commands = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", page.read_text())
    assert any(b"set_animation" in base64.b64decode(c) for c in commands), "no recording in the page"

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
        "--window-size=1000,700",
        f"--user-data-dir={tmp_path / 'profile'}",
        # No name resolves: the page must play without any network.
        "--host-resolver-rules=MAP * ~NOTFOUND",
    ):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    browser = webdriver.Chrome(service=Service(driver_path), options=options)
    try:
        browser.get(page.as_uri())
        # Poll (bounded) until the WebGL canvas shows every controller's colour;
        # a blank or grey canvas never does. 30 s is generous for software GL.
        masks, deadline = {}, time.monotonic() + 30.0
        while True:
            screenshot = browser.get_screenshot_as_png()
            image = np.asarray(Image.open(io.BytesIO(screenshot)).convert("RGB")).astype(int)
            masks = {name: _colour_pixels(image, controller_colour(name, i), 40) for i, name in enumerate(SHOWN)}
            if all(m.sum() > 100 for m in masks.values()) or time.monotonic() > deadline:
                break
            time.sleep(0.5)
        log = browser.get_log("browser")
        canvases = browser.execute_script("return document.querySelectorAll('canvas').length")
    finally:
        browser.quit()
    (tmp_path / "replay_screenshot.png").write_bytes(screenshot)
    print(f"screenshot: {tmp_path / 'replay_screenshot.png'}")
    errors = [entry for entry in log if entry["level"] == "SEVERE"]
    assert not errors, f"script errors: {errors}"
    assert canvases >= 1
    # Each acrobot is a 3 m tall pair of links, a few hundred pixels long and a
    # few wide at this camera (about 600 pixels of the colour within 40 levels,
    # shading varies); 100 is a fraction of one link and far above zero, which a
    # blank canvas gives. tab:pink is in nothing of the scene (Meshcat's
    # axes triad is red, green, blue): the same test must find none of it.
    counts = {name: int(m.sum()) for name, m in masks.items()}
    assert all(c > 100 for c in counts.values()), counts
    assert _colour_pixels(image, controller_colour("unknown", 3), 40).sum() == 0  # tab:pink, on no acrobot here
    # Side by side along +y, which this camera shows left to right.
    columns = [np.nonzero(masks[name])[1].mean() for name in SHOWN]
    assert columns == sorted(columns), dict(zip(SHOWN, columns, strict=True))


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


def test_live_meshcat_holds_every_controllers_links_and_name_plate(short_runs):
    from pydrake.geometry import Meshcat

    meshcat = Meshcat()
    visualize.show_in_meshcat(short_runs.trajectories, meshcat=meshcat, realtime_rate=0.0)
    for name in SHOWN:
        for link in ("base", "link1", "link2"):
            assert meshcat.HasPath(f"/drake/visualizer/{name}/acrobot/{link}"), (name, link)
        assert meshcat.HasPath(f"/drake/visualizer/{name}_name_plate"), name
