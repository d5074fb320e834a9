"""The browser viewer, driven in a real headless Chromium (Debian's, via playwright).

Screenshots go to out/test_artifacts/viewer/ (look at them). Waits are on simulated time
or on page text, never asserted on: a slow host only makes the tests slower.
"""

from __future__ import annotations

import dataclasses
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from vfix.errors import DegenerateHullError, InvalidInputError
from vfix.viewer import LiveSession, LiveViewer, ReplayViewer, load_run

ROOT = Path(__file__).parents[1]
SCENARIO = ROOT / "scenarios" / "fixture_in_path.toml"
ARTIFACTS = ROOT / "out" / "test_artifacts" / "viewer"
CHROMIUM = "/usr/bin/chromium"
#: Software WebGL: this machine has no GPU.
CHROMIUM_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"]
PANEL_PX = 420  # the GUI panel's width on the right of the page
#: A software-rendered frame of the page took 3-30 s on this loaded 2-core machine.
SHOT_TIMEOUT_MS = 180_000


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    assert Path(CHROMIUM).is_file(), "no /usr/bin/chromium: run `make install` (system-deps)"
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture
def viewer():
    v = LiveViewer(LiveSession(SCENARIO, "qp")).start()
    yield v
    v.stop()


def open_page(browser, url: str, text: str = "min distance", size=(800, 560)):
    page = browser.new_page(viewport={"width": size[0], "height": size[1]})
    page.goto(url)
    page.get_by_text(text).wait_for(timeout=60_000)
    page.wait_for_function(  # the 3-D view's canvas laid out (viser has a hidden one)
        "() => [...document.querySelectorAll('canvas')].some(c => c.width > 100)",
        timeout=60_000,
    )
    return page


def run_sim_for(session: LiveSession, seconds: float, wall_limit_s: float = 120.0) -> None:
    """Wait until the simulation has advanced ``seconds`` of simulated time."""
    end, deadline = session.frame.t_s + seconds, time.monotonic() + wall_limit_s
    while session.frame.t_s < end and time.monotonic() < deadline:
        time.sleep(0.05)
    assert session.frame.t_s >= end, "the simulation did not advance"


def canvas_colours(path: Path) -> tuple[int, float]:
    """Distinct colours (4 bits per channel, >= 0.1 % of the pixels) of the 3-D view left
    of the panel, and the fraction of pixels that differ from the most common colour."""
    img = np.asarray(Image.open(path).convert("RGB"))[:, :-PANEL_PX] // 16
    codes = (img[..., 0].astype(int) << 8) | (img[..., 1].astype(int) << 4) | img[..., 2]
    counts = np.bincount(codes.ravel())
    frequent = int((counts >= 0.001 * codes.size).sum())
    return frequent, 1.0 - counts.max() / codes.size


def test_page_renders_the_scene_and_lists_every_fixture(browser, viewer) -> None:
    page = open_page(browser, viewer.url, size=(1280, 800))  # the README's picture
    viewer.set_handle([0.535, 0.0, 0.042])  # toward the target, through the fixture
    run_sim_for(viewer.session, 1.5)
    assert viewer.session.frame.active == ("vf_vessel",)  # drawn red
    shot = ARTIFACTS / "live_page.png"
    page.screenshot(path=str(shot), timeout=SHOT_TIMEOUT_MS)
    colours, covered = canvas_colours(shot)
    assert colours >= 8 and covered >= 0.03, (colours, covered)
    text = page.inner_text("body")
    names = viewer.session.frame.fixtures
    assert names and all(n in text for n in names)
    assert set(viewer.view.fixture_names) == set(names)  # scene nodes /fixtures/<name>
    page.close()


def test_a_blank_page_fails_the_pixel_check(browser, tmp_path) -> None:
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    page.set_content("<canvas style='width:100%;height:100%'></canvas>")
    page.screenshot(path=str(tmp_path / "blank.png"), timeout=SHOT_TIMEOUT_MS)
    colours, covered = canvas_colours(tmp_path / "blank.png")
    assert colours < 8 and covered < 0.03
    page.close()


def test_the_handle_moves_the_tip_and_the_fixture_holds(viewer) -> None:
    s = viewer.session
    fixture = s.runner.fixture_set.get("vf_vessel")
    start = s.frame.tip_m
    goal = np.array([0.535, 0.0, 0.042])  # the target, straight through the fixture
    assert viewer.set_handle(goal) == ""
    run_sim_for(s, 3.0)
    tip = s.frame.tip_m
    assert np.linalg.norm(tip - start) > 0.05
    inside = fixture.vertices.mean(axis=0)  # the hull's centroid: deep inside
    assert viewer.set_handle(inside) == ""
    run_sim_for(s, 2.0)
    report = s.runner.fixture_judge.report()
    assert report.collisions == 0 and report.min_distance_m > 0.0
    assert s.runner.organ_judge.report().collisions == 0
    assert fixture.signed_distance(s.frame.tip_m[None])[0] > 0.0
    assert s.frame.rcm_error_m < 1e-3


def test_marking_four_points_through_the_page_adds_a_fixture(browser, viewer) -> None:
    s = viewer.session
    page = open_page(browser, viewer.url, size=(1024, 640))
    cycles = s.frame.cycles
    page.get_by_role("button", name="Close fixture").click()  # no marks yet
    page.get_by_text("DegenerateHullError").wait_for(timeout=30_000)
    run_sim_for(s, 0.2)
    assert s.running and s.frame.cycles > cycles  # the error did not stop the simulation
    home = s.frame.tip_m
    corners = home + 0.02 * np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]])
    for k, corner in enumerate(corners, start=1):
        viewer.set_handle(corner)
        run_sim_for(s, 0.6)
        page.get_by_role("button", name="Mark point").click()
        page.get_by_text(f"marks {k}").wait_for(timeout=30_000)
    viewer.set_handle(home + [0.0, -0.05, 0.02])  # step out before closing it
    run_sim_for(s, 1.0)
    version = s.frame.fixture_version
    page.get_by_role("button", name="Close fixture").click()
    page.get_by_text("added fixture").wait_for(timeout=30_000)
    assert "marked_1" in s.runner.fixture_set and s.frame.fixture_version > version
    marked = s.runner.fixture_set.get("marked_1")
    assert len(marked.key_points) == 5  # 2 cm apart, merge radius 8 mm: none merged
    run_sim_for(s, 0.2)
    page.get_by_text("marked_1").first.wait_for(timeout=30_000)
    assert "marked_1" in viewer.view.fixture_names
    page.screenshot(path=str(ARTIFACTS / "live_page_marked.png"), timeout=SHOT_TIMEOUT_MS)
    page.close()
    # the controller follows the new fixture: the hand pushes into it, the tip stays out
    viewer.set_handle(marked.vertices.mean(axis=0))
    run_sim_for(s, 2.0)
    assert marked.signed_distance(s.frame.tip_m[None])[0] > 0.0
    assert s.runner.fixture_judge.report().collisions == 0


def test_remove_and_replace_from_the_page(viewer) -> None:
    s = viewer.session
    viewer.select_fixture("vf_vessel")
    assert "UnknownFixtureError" not in viewer.press("Replace fixture")
    assert viewer.last_error.startswith("DegenerateHullError")  # no marks: nothing changed
    assert s.runner.fixture_set.get("vf_vessel") is not None
    assert viewer.press("Remove fixture") == "removed 'vf_vessel'"
    run_sim_for(s, 0.2)
    deadline = time.monotonic() + 30.0
    while viewer._pick.value and time.monotonic() < deadline:  # the page refreshes at 30 Hz
        time.sleep(0.05)
    assert "vf_vessel" not in s.frame.fixtures and "vf_vessel" not in viewer.view.fixture_names
    assert "no fixture to act on" in viewer.press("Remove fixture")


def test_a_failing_page_action_shows_a_typed_error_and_the_sim_runs_on(viewer) -> None:
    s = viewer.session
    assert viewer.set_handle([np.nan, 0, 0]).startswith("InvalidInputError")
    viewer._controller.value = "nope"  # a forged or stale option: refused, and not shown
    assert viewer.last_error.startswith("UnknownBackendError")
    assert viewer._controller.value == s.runner.controller_name == "qp"
    with pytest.raises(InvalidInputError):
        s.set_goal("not a point")
    with pytest.raises(DegenerateHullError):
        s.close_fixture()

    def broken() -> str:
        raise RuntimeError("planted bug")

    viewer._handlers["Clear marks"] = broken  # a bug in an action's own code
    assert viewer.press("Clear marks") == "ViewerError: RuntimeError: planted bug"
    cycles = s.frame.cycles
    run_sim_for(s, 0.2)
    assert s.running and s.frame.cycles > cycles
    with pytest.raises(InvalidInputError):
        viewer.press("No such button")


def test_switch_pause_reset_from_the_page(viewer) -> None:
    s = viewer.session
    viewer._controller.value = "apf"  # as the page's dropdown does
    run_sim_for(s, 0.1)
    assert s.frame.controller == "apf" and viewer.last_error == ""
    assert viewer.press("Pause") == "paused"
    t = s.frame.t_s
    time.sleep(0.3)
    assert s.frame.paused and s.frame.t_s == t
    assert viewer.press("Resume") == "running"
    viewer.set_handle(s.frame.tip_m + [0.0, 0.0, -0.03])
    run_sim_for(s, 0.5)
    assert viewer.press("Reset") == "reset"
    assert s.frame.t_s < 0.2
    np.testing.assert_allclose(s.frame.goal_m, s.frame.tip_m, atol=1e-3)


def _viewer_threads() -> list[str]:
    return [t.name for t in threading.enumerate() if t.name.startswith("vfix-")]


def _port_open(port: int) -> bool:
    with socket.socket() as sock:
        return sock.connect_ex(("127.0.0.1", port)) == 0


def test_two_tabs_a_closed_tab_and_a_clean_shutdown(browser) -> None:
    before = threading.active_count()
    v = LiveViewer(LiveSession(SCENARIO, "qp")).start()
    port = v.port
    # Small tabs: two software-rendered 3-D views share one GPU process.
    first = open_page(browser, v.url, size=(480, 360))
    second = open_page(browser, v.url, size=(480, 360))
    assert len(v.server.get_clients()) == 2
    first.close()
    s = v.session
    run_sim_for(s, 0.3)
    t_shown = second.inner_text("body")
    run_sim_for(s, 0.5)
    assert second.inner_text("body") != t_shown  # the open tab still follows
    v.press("Mark point")
    second.get_by_text("marks 1").wait_for(timeout=30_000)
    second.close()
    v.stop()
    assert not s.running and _viewer_threads() == []
    assert not _port_open(port)
    deadline = time.monotonic() + 10.0
    while threading.active_count() > before and time.monotonic() < deadline:
        time.sleep(0.1)
    assert threading.active_count() <= before


def test_vfix_view_serves_and_stops_on_ctrl_c() -> None:
    """Started with SIGINT ignored, as a job that a non-interactive shell backgrounds
    inherits it (``make test &`` did): Ctrl-C stops the command all the same. On a hang the
    failure shows every thread's stack (``vfix view`` dumps them on SIGUSR1).
    """
    with socket.socket() as sock:  # a free port for the server
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    with tempfile.TemporaryFile(mode="w+") as err:
        proc = subprocess.Popen(
            [sys.executable, "-m", "vfix.cli", "view", str(SCENARIO), "--port", str(port)],
            stdout=subprocess.PIPE, stderr=err, text=True,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
        )  # fmt: skip
        try:
            # viser prints its banner first; the command's own line says where to look
            line = next((x for x in proc.stdout if x.startswith("vfix view: open")), "")
            assert f"http://127.0.0.1:{port}" in line
            assert _port_open(port)
            proc.send_signal(signal.SIGINT)
            try:
                assert proc.wait(30) == 0
            except subprocess.TimeoutExpired:
                proc.send_signal(signal.SIGUSR1)
                time.sleep(2.0)
                err.seek(0)
                pytest.fail(f"vfix view still running 30 s after Ctrl-C:\n{err.read()[-6000:]}")
        finally:
            if proc.poll() is None:
                proc.kill()
    assert not _port_open(port)


def test_replay_of_a_run_directory(browser, tmp_path) -> None:
    from vfix.scenarios import load_scenario
    from vfix.sim import run_episode
    from vfix.sim.outputs import write_episode

    scenario = load_scenario(SCENARIO)
    short = dataclasses.replace(scenario, duration_s=1.0)
    write_episode(run_episode(short, "qp"), tmp_path, render=False)
    rec = load_run(tmp_path)
    assert rec.q.shape == (1000, 7) and {f.name for f in rec.fixtures} == {"vf_vessel"}
    with ReplayViewer(rec) as v:
        page = open_page(browser, v.url, "fixture distance (judge)")
        for t in (0.0, 0.5, 0.999):
            v.slider.value = t  # as the page's slider does
            k = rec.index_at(t)
            scene = v.scene
            tip = scene.data.xpos[scene.tip_body_id]
            recorded = [rec.columns[f"tip_{a}_m"][k] for a in "xyz"]
            np.testing.assert_allclose(tip, recorded, atol=1e-6)
        page.get_by_text("t 0.999 s").wait_for(timeout=30_000)
        page.screenshot(path=str(ARTIFACTS / "replay_page.png"), timeout=SHOT_TIMEOUT_MS)
        colours, covered = canvas_colours(ARTIFACTS / "replay_page.png")
        assert colours >= 8 and covered >= 0.03, (colours, covered)
        page.close()
