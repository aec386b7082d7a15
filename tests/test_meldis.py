"""Meldis: the scene reaches LCM in-process (``memq://``), and a real Meldis
process, started and always stopped here, holds every controller's acrobot."""

import base64
import dataclasses
import os
import re
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request

import numpy as np
import pytest
from drake import lcmt_viewer_draw, lcmt_viewer_load_robot
from pydrake.lcm import DrakeLcm

from acrobot_drake import viz as visualize
from acrobot_drake.controllers import make_controller
from acrobot_drake.loop import simulate
from acrobot_drake.viz.replay import TRAIL_BEADS

# Real processes, a browser or the whole benchmark: minutes on a busy machine.
pytestmark = pytest.mark.slow

LINKS = ("base", "link1", "link2")


def _collect(lcm):
    loads, draws = [], []
    lcm.Subscribe("DRAKE_VIEWER_LOAD_ROBOT", lambda data: loads.append(lcmt_viewer_load_robot.decode(data)))
    lcm.Subscribe("DRAKE_VIEWER_DRAW", lambda data: draws.append(lcmt_viewer_draw.decode(data)))
    return loads, draws


def _drain(lcm):
    while lcm.HandleSubscriptions(0) > 0:
        pass


def test_simulation_publishes_load_and_draw_messages_for_every_link(scenario, design):
    # simulate(meldis_lcm=...) still publishes the single simulated acrobot.
    lcm = DrakeLcm("memq://")
    loads, draws = _collect(lcm)
    sc = dataclasses.replace(scenario, duration=0.2)
    simulate(scenario=sc, controller=make_controller("lqr", design=design, scenario=sc), meldis_lcm=lcm)
    _drain(lcm)
    assert loads, "no load message"
    loaded = {link.name.split("::")[-1] for link in loads[0].link}
    assert {"base", "link1", "link2"} <= loaded, loaded
    # DrakeVisualizer draws at 1/64 s by default over 0.2 s: several frames,
    # each posing all three links.
    assert len(draws) >= 5
    assert {name.split("::")[-1] for name in draws[-1].link_name} >= {"link1", "link2"}


def _pitch(quaternion_wxyz) -> float:
    """Rotation angle about +y of a quaternion that rotates about y only, rad."""
    w, _, y, _ = quaternion_wxyz
    return 2.0 * np.arctan2(y, w)


def test_side_by_side_replay_publishes_every_link_of_every_controller(paper_runs):
    trajectories = paper_runs.trajectories  # lqr, mpc, mpc_paper, passive; 5 s
    names = list(trajectories)
    lcm = DrakeLcm("memq://")
    loads, draws = _collect(lcm)
    visualize.show_in_meldis(trajectories, lcm=lcm, realtime_rate=0.0)
    _drain(lcm)

    assert len(loads) == 1, "one load message for the whole scene"
    links = {link.name: link for link in loads[0].link}
    for i, name in enumerate(names):
        for link in LINKS:
            assert f"viewer_plant::{name}::acrobot::{link}" in links, (name, link, sorted(links))
        # Link 1 and link 2 in the controller's two shades (float32 on the wire: 1e-6).
        for link, shade in zip(("link1", "link2"), visualize.link_shades(name, i), strict=True):
            cylinders = [g for g in links[f"viewer_plant::{name}::acrobot::{link}"].geom if g.type == g.CYLINDER]
            assert len(cylinders) == 1, (name, link)
            np.testing.assert_allclose(cylinders[0].color[:3], shade, atol=1e-6, err_msg=f"{name} {link}")
        # The shoulder and elbow markers ride on link 1.
        spheres = [g for g in links[f"viewer_plant::{name}::acrobot::link1"].geom if g.type == g.SPHERE]
        assert len(spheres) == 2, name
        # The trail: its beads, fading (alpha decreasing from the newest).
        beads = [links[f"viewer_plant::{name}::trail::bead{j}"] for j in range(TRAIL_BEADS)]
        alphas = [bead.geom[0].color[3] for bead in beads]
        assert all(b < a for a, b in zip(alphas, alphas[1:], strict=False)), alphas
    # The name plates: one textured mesh per controller, on the world body (with the stands and the floor).
    plates = sorted(
        g.string_data.rsplit("/", 1)[-1] for g in links["world"].geom if g.string_data.endswith("_plate.obj")
    )
    assert plates == sorted(f"{name}_plate.obj" for name in names)

    # 5 s at 1/64 s: a draw at t = 0 and every 15.625 ms up to 5 s -> 321.
    assert len(draws) == 321, len(draws)
    beads = range(TRAIL_BEADS)
    for draw in draws:
        assert set(draw.link_name) == {f"viewer_plant::{n}::acrobot::{link}" for n in names for link in LINKS} | {
            f"viewer_plant::{n}::trail::bead{j}" for n in names for j in beads
        }
    # The poses are the logs at simulated time: link1 is pitched by q1 and link2
    # by q1 + q2 about y, at the base's offset along y. The logs are linearly
    # interpolated between the 10 ms samples (first-order hold); the wire holds
    # float32 quaternions, so 1e-5 rad is a bound well above their rounding
    # (~1e-7) and far below a one-sample shift (|q1dot| dt ~ 1e-3 rad here).
    for k in (0, 100, 320):
        # Draw k is published at t = k / 64 s; its timestamp holds whole ms only.
        draw, t = draws[k], k * visualize.PUBLISH_PERIOD_S
        assert abs(draw.timestamp / 1000.0 - t) < 1e-3
        pose = {
            n: (np.array(p), np.array(q))
            for n, p, q in zip(draw.link_name, draw.position, draw.quaternion, strict=True)
        }
        for i, name in enumerate(names):
            tr = trajectories[name]
            times = np.append(tr.t, tr.t[-1] + tr.t[1] - tr.t[0])
            q1 = np.interp(t, times, np.unwrap(np.append(tr.x[:, 0], tr.x_final[0])))
            q12 = q1 + np.interp(t, times, np.unwrap(np.append(tr.x[:, 2], tr.x_final[2])))
            base_p, _ = pose[f"viewer_plant::{name}::acrobot::base"]
            np.testing.assert_allclose(base_p, [0.0, visualize.SPACING_M * (i - 1.5), 0.0], atol=1e-6)  # 4 in a row
            for link, angle in (("link1", q1), ("link2", q12)):
                _, quat = pose[f"viewer_plant::{name}::acrobot::{link}"]
                error = np.angle(np.exp(1j * (_pitch(quat) - angle)))
                assert abs(error) < 1e-5, f"{name} {link} at t = {t}: pitch off by {error:.3g} rad"


# --- a real Meldis ---------------------------------------------------------


def _free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def meldis(tmp_path):
    """A Meldis process on its own HTTP port and its own LCM URL (a private UDP
    port, so no other LCM traffic on this machine reaches it), with an idle
    timeout as a safety net; always stopped here."""
    http_port = _free_port(socket.SOCK_STREAM)
    lcm_url = f"udpm://239.255.76.67:{_free_port(socket.SOCK_DGRAM)}?ttl=0"
    env = dict(os.environ, LCM_DEFAULT_URL=lcm_url)
    log = (tmp_path / "meldis.log").open("w")
    proc = subprocess.Popen(
        [
            *(sys.executable, "-m", "pydrake.visualization.meldis", "-p", str(http_port), "--idle-timeout", "120"),
            *("--meshcat-params", str(visualize.meldis_camera_file())),  # the README's command
        ],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    try:
        url = f"http://localhost:{http_port}"
        deadline = time.monotonic() + 60.0
        while True:
            if proc.poll() is not None:
                pytest.fail(f"Meldis exited with {proc.returncode}: {(tmp_path / 'meldis.log').read_text()}")
            try:
                urllib.request.urlopen(url, timeout=2).read()
                break
            except (urllib.error.URLError, ConnectionError, TimeoutError):
                if time.monotonic() > deadline:
                    pytest.fail("Meldis did not serve HTTP within 60 s")
                time.sleep(0.2)
        yield {"url": url, "env": env, "log": tmp_path / "meldis.log"}
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
        log.close()


def _scene_paths(download_html: str) -> set[str]:
    """Meshcat paths in a Meldis /download page (base64 msgpack commands)."""
    paths = set()
    for blob in re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", download_html):
        for path in re.findall(rb"/DRAKE_VIEWER/[A-Za-z0-9_/.\-]+", base64.b64decode(blob)):
            paths.add(path.decode())
    return paths


def test_real_meldis_shows_every_controllers_acrobot_after_compare_meldis(meldis, tmp_path):
    out = tmp_path / "results"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "acrobot_drake.compare",
            "--out",
            str(out),
            "--duration",
            "0.5",
            "--no-plots",
            "--meldis",
        ],
        env=meldis["env"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert "replaying in real time to Meldis" in proc.stderr
    # --meldis writes the replay page by default.
    assert (out / "replay.html").is_file()
    wanted = {f"viewer_plant/{name}/acrobot/{link}" for name in ("lqr", "mpc", "mpc_paper") for link in LINKS}
    # Meldis handles LCM on its own thread: poll its scene, bounded.
    deadline = time.monotonic() + 30.0
    while True:
        html = urllib.request.urlopen(meldis["url"] + "/download", timeout=10).read().decode()
        found = {w for w in wanted if any(p.split("/", 3)[-1].startswith(w) for p in _scene_paths(html))}
        if found == wanted or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    assert found == wanted, f"missing from Meldis: {sorted(wanted - found)}; log: {meldis['log'].read_text()}"
