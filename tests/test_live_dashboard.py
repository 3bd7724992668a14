"""The dashboard in a real headless browser (Debian's chromium, driven by Playwright): a service, a replay, the page."""

import os
import shutil
from pathlib import Path

import pytest

from livetools import REPO, client, endpoint, service_process, wait_alive, wait_for_states, wait_until
from stagetrack.cli.live import free_port
from stagetrack.live.replay import Recording, replay

pytestmark = [pytest.mark.live, pytest.mark.realdata]

sync_api = pytest.importorskip("playwright.sync_api", reason="the browser extra (playwright) is not installed")
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
# What this machine's Chromium needs headless: no sandbox as root, no GPU, no calls home.
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--no-first-run", "--disable-sync", "--disable-quic"]
#: Where the screenshot is kept (CI keeps the folder as an artefact).
ARTIFACTS = Path(os.environ.get("STAGETRACK_ARTIFACTS", REPO / "test-artifacts"))


@pytest.fixture(scope="module")
def browser():
    if not Path(CHROMIUM).exists():
        pytest.skip("Debian's chromium is not installed (.ci/run installs it: apt-get install chromium)")
    with sync_api.sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS, headless=True)
        yield chromium
        chromium.close()


def card_shows(page, station: str, frame: int) -> bool:
    return page.evaluate(f"document.querySelector('[data-station={station}]')?.dataset.frame") == str(frame)


def test_dashboard_shows_steps_confidence_time_left_and_recent_actions(browser, tv_bench, tmp_path):
    trial, observations, fitted, fitted_path = tv_bench
    plant = tmp_path / "plant.yaml"
    plant.write_text(
        f"tracker: {{method: baseline-prob, fitted: {fitted_path}}}\n"
        "stations: [{name: cell_1, tracker: {method: hmm}}, {name: cell_2}, {name: cell_3}]\n"
    )
    where, web = endpoint(), f"127.0.0.1:{free_port()}"
    recording = Recording(trial, observations, "stgcn")
    with (
        service_process("--config", str(plant), "--listen", where, "--no-scouting", "--dashboard", web, "--stale-after", "1") as process,
        client(where) as session,
    ):
        wait_alive(session, "cell_3")
        replay(session, "cell_1", recording, speed=0, frames=1400)
        replay(session, "cell_2", recording, speed=0, frames=800)
        states = wait_for_states(session, ["cell_1", "cell_2"], timeout_s=5)
        # dict.update returns None: the lambda asks again, then reads the frame.
        wait_until(lambda: states.update(wait_for_states(session, ["cell_1"], 1)) or states["cell_1"].frame == 1399,
                   what="cell_1 at frame 1399")
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        page.goto(f"http://{web}/")
        wait_until(lambda: card_shows(page, "cell_1", 1399) and card_shows(page, "cell_2", 799), what="the cards")
        page.wait_for_function("document.querySelector('[data-station=cell_3]').classList.contains('stale')")
        for name in ("cell_1", "cell_2"):
            state = wait_for_states(session, [name], timeout_s=5)[name]
            card = page.locator(f"[data-station={name}]")
            assert card.locator(".step.current").get_attribute("data-step") == str(state.step)
            assert card.locator(".step.done").count() == state.step
            assert card.locator(".step").count() == trial.task.n_steps
            assert card.locator(".current-step").inner_text() == state.step_name
            confidence = "—" if state.confidence is None else f"{round(state.confidence * 100)} %"
            assert card.locator(".confidence").inner_text() == confidence
            left = "—" if state.step_remaining_s is None else f"{state.step_remaining_s:.1f} s"
            assert card.locator(".step-left").inner_text() == left
            actions = card.locator(".recent .action")
            assert actions.count() >= 1 and actions.last.inner_text() == state.action_name
        assert page.locator("[data-station=cell_1] .confidence").inner_text().endswith("%")
        assert page.locator("[data-station=cell_3] .status").inner_text() == "stale: no input"
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / "dashboard.png"), full_page=True)
        replay(session, "cell_1", recording, speed=0, start_frame=1400, frames=100)
        wait_until(lambda: card_shows(page, "cell_1", 1499), what="the page to follow the replay without a reload")
        page.close()
    assert process.returncode == 0


def test_the_page_shows_a_tracker_s_forecasts(browser):
    """A tracker that forecasts (as issue #6's will) has its time left shown; here a stand-in that always says 12.3 s."""
    import dataclasses
    import threading

    from stagetrack.datasets.synthetic import builtin_profiles, synthetic_trials
    from stagetrack.durations import fit_durations
    from stagetrack.live.dashboard import DashboardServer
    from stagetrack.live.schema import ObsMessage
    from stagetrack.live.station import Station
    from stagetrack.trackers.hmm import HMMFilter

    class Forecasting(HMMFilter):
        def estimate(self):
            return dataclasses.replace(super().estimate(), step_remaining_s=12.3, task_remaining_s=95.04)

    trials = synthetic_trials(builtin_profiles()["lack_side_table"], 3, seed=5)
    station = Station("cell_9", Forecasting(fit_durations(trials[0].task, trials)))
    for frame in range(5):
        station.observe(ObsMessage(timestamp=0.0, frame=frame, action=0))
    service = type("Service", (), {"stations": {"cell_9": station}})()
    web = f"127.0.0.1:{free_port()}"
    server = DashboardServer(service, web).start()
    try:
        page = browser.new_page()
        page.goto(f"http://{web}/")
        wait_until(lambda: card_shows(page, "cell_9", 4), what="the card")
        assert page.locator("[data-station=cell_9] .step-left").inner_text() == "12.3 s"
        assert page.locator("[data-station=cell_9] .task-left").inner_text() == "95.0 s"
        assert page.locator("[data-station=cell_9] .recent .action").inner_text() == "NA"
        page.close()
    finally:
        server.close()
    assert not any(t.name == "stagetrack-dashboard" for t in threading.enumerate())
