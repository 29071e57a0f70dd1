"""The viewer in a real browser: headless Chromium (Debian's chromium, chromium-driver), selenium.

An exported page (from a file:// URL, with the network switched off) and a served page of
a short trial: play advances the step, the page draws as many pucks and robots as the
trial has, the PC it shows at a step is metrics.csv's, hovering a robot names its state,
and no request leaves an exported page.  Screenshots are kept under pytest's tmp_path.
"""

import csv
import json
import logging
import shutil
import tempfile
import time
from pathlib import Path

import pytest

from tools.config import config_from_dict
from tools.trial import run_trial
from tools.viewer.export import export_html
from tools.viewer.server import serving
from tools.viewer.trace import TRACE_DIR, chunk_name, read_trace

logging.getLogger("platforms.pybullet_sim").setLevel(logging.ERROR)

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"


def _missing_browser_parts() -> list[str]:
    """What of the browser is not installed, each with the Debian package that has it."""
    parts = [("chromium", CHROMIUM, "chromium"), ("chromedriver", CHROMEDRIVER, "chromium-driver")]
    return [
        f"{name} ({path}; package {pkg})" for name, path, pkg in parts if not Path(path).is_file()
    ]


if _missing_browser_parts():
    pytest.skip(
        f"not found: {', '.join(_missing_browser_parts())}: "
        "apt-get install -y chromium chromium-driver (.ci/run does)",
        allow_module_level=True,
    )
webdriver = pytest.importorskip(
    "selenium.webdriver", reason="selenium is not installed (it is in the 'test' extra)"
)
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.action_chains import ActionChains  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.common.keys import Keys  # noqa: E402

pytestmark = pytest.mark.slow
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1440,900",
)


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    out = tmp_path_factory.mktemp("browser") / "short_trial"
    cfg = config_from_dict(
        {
            "steps": 300,
            "pucks": {"count": 16, "colours": 2},
            "robots": {"count": 3},
            "outputs": {"every": 50, "trace_every": 5, "progress": False},
        }
    )
    run_trial(cfg, out)
    return out


@pytest.fixture(scope="module")
def driver():
    profile = tempfile.mkdtemp(prefix="cachecons-chromium-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in (*FLAGS, f"--user-data-dir={profile}"):
        opts.add_argument(flag)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    d = webdriver.Chrome(options=opts, service=Service(CHROMEDRIVER))
    d.set_script_timeout(20)
    try:
        yield d
    finally:
        d.quit()
        shutil.rmtree(profile, ignore_errors=True)


def _metrics(trial):
    with open(trial / "metrics.csv", newline="") as fh:
        return [(int(r["step"]), float(r["pc"])) for r in csv.DictReader(fh)]


def state(d):
    return d.execute_script("return window.cachecons.state()")


def wait_ready(d, timeout=20):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        s = d.execute_script("return window.cachecons ? window.cachecons.state() : null")
        if s and (s["ready"] or s["error"]):
            assert not s["error"], s["error"]
            return s
        time.sleep(0.05)
    raise AssertionError(f"the page never got ready: {d.get_log('browser')}")


def errors_logged(d):
    return [e for e in d.get_log("browser") if e["level"] == "SEVERE"]


def check_page(d, trial, shot: Path):
    """Play, count what is drawn, read the PC shown at metric steps; save a screenshot."""
    t = read_trace(trial)
    s = wait_ready(d)
    assert s["nFrames"] == len(t) and s["lastStep"] == 300 and s["source"] == "trace"
    assert s["index"] == 0 and s["step"] == 0
    assert (s["drawnPucks"], s["drawnRobots"]) == (16, 3) == (s["nPucks"], s["nRobots"])
    # play: the step advances by itself; pause stops it
    d.find_element(By.ID, "play").click()
    end = time.monotonic() + 10
    while state(d)["step"] == 0 and time.monotonic() < end:
        time.sleep(0.05)
    s = state(d)
    assert s["playing"] and s["step"] > 0
    d.find_element(By.ID, "play").click()
    paused = state(d)
    time.sleep(0.3)
    assert not paused["playing"] and state(d)["step"] == paused["step"]
    # keys: End, then one back, Home
    body = d.find_element(By.TAG_NAME, "body")
    body.send_keys(Keys.END)
    assert state(d)["step"] == 300
    body.send_keys(Keys.ARROW_LEFT)
    assert state(d)["step"] == 295
    body.send_keys(Keys.HOME)
    assert state(d)["step"] == 0
    # a click on the chart shows that step; Z zooms the chart's axis
    chart = d.find_element(By.ID, "pc-chart")
    box = d.execute_script("return window.cachecons.state().chart")
    x = box["L"] + 0.5 * box["pw"] - chart.rect["width"] / 2
    ActionChains(d).move_to_element_with_offset(chart, x, 0).click().perform()
    assert abs(state(d)["step"] - 150) <= 5
    body.send_keys("z")
    assert d.find_element(By.ID, "zoom").get_attribute("value") == "10"
    s, box = state(d), state(d)["chart"]
    assert box["x1"] - box["x0"] == 4 * 50  # 1/10 of 300 steps is less than 4 metric records
    assert box["x0"] < s["step"] < box["x1"]
    body.send_keys("z", "z", Keys.HOME)
    assert state(d)["chart"]["x1"] == 300
    # the PC shown at a step is metrics.csv's record at or before it
    for step, pc in _metrics(trial):
        for shown in {step, min(step + 25, 300)}:
            d.execute_script(f"window.cachecons.seekStep({shown})")
            s = state(d)
            assert s["step"] == shown and s["pcStep"] == step
            text = d.find_element(By.ID, "pc-now").text
            assert text == s["pcText"] == f"{pc:.2f} %", (shown, text)
            assert (s["drawnPucks"], s["drawnRobots"]) == (16, 3)
    # hovering a robot names its state and what it carries
    d.execute_script("window.cachecons.seekStep(150)")
    i = int(list(t.steps).index(150))
    spot = d.execute_script("return window.cachecons.robots()")[1]
    canvas = d.find_element(By.ID, "arena")
    rect = canvas.rect
    ActionChains(d).move_to_element_with_offset(
        canvas, spot["x"] - rect["width"] / 2, spot["y"] - rect["height"] / 2
    ).perform()
    tip = d.find_element(By.ID, "tooltip")
    assert tip.is_displayed()
    assert "Robot 1" in tip.text and f"state: {t.state_names[t.state[i, 1]]}" in tip.text
    carries = "nothing" if t.carried[i, 1] == -1 else "puck"
    assert "carrying:" in tip.text and carries in tip.text
    d.save_screenshot(str(shot))
    assert shot.stat().st_size > 10_000
    assert errors_logged(d) == []


def test_exported_page_offline(driver, trial, tmp_path):
    page = export_html(trial, tmp_path / "short_trial.html")
    driver.get_log("performance")  # drop what came before
    driver.execute_cdp_cmd("Network.enable", {})
    driver.execute_cdp_cmd(
        "Network.emulateNetworkConditions",
        {"offline": True, "latency": 0, "downloadThroughput": 0, "uploadThroughput": 0},
    )
    try:
        driver.get(page.as_uri())
        check_page(driver, trial, tmp_path / "exported.png")
        requested = [
            json.loads(e["message"])["message"]["params"]["request"]["url"]
            for e in driver.get_log("performance")
            if '"Network.requestWillBeSent"' in e["message"]
        ]
        resources = driver.execute_script(
            "return performance.getEntriesByType('resource').map(e => e.name)"
        )
    finally:
        driver.execute_cdp_cmd(
            "Network.emulateNetworkConditions",
            {"offline": False, "latency": 0, "downloadThroughput": -1, "uploadThroughput": -1},
        )
    assert requested == [page.as_uri()]  # the page itself, nothing else
    assert resources == []


def test_served_page(driver, trial, tmp_path):
    with serving(trial) as server:
        driver.get(server.url)
        check_page(driver, trial, tmp_path / "served.png")
        assert driver.find_element(By.ID, "status").text == "finished"
        # Read in one script: the page redraws its file list as it polls, so elements
        # found one call earlier can be gone by the next (a stale element).
        links = driver.execute_script(
            "return [...document.querySelectorAll('#files a')].map(a => a.textContent)"
        )
        assert "metrics.csv" in links


def test_a_cut_trace_says_where_it_stops(driver, trial, tmp_path):
    cut = tmp_path / "cut"
    shutil.copytree(trial, cut)
    run_dir = cut
    chunk = run_dir / TRACE_DIR / chunk_name(0)
    chunk.write_bytes(chunk.read_bytes()[:100])
    with serving(run_dir) as server:
        driver.get(server.url)
        s = wait_ready(driver)
        assert s["nFrames"] == 0 and "chunk_000000.npz is unreadable" in s["stop"]
        note = driver.find_element(By.ID, "frame-note")
        assert note.is_displayed() and "is unreadable (truncated or half-written)" in note.text
        assert s["drawnPucks"] == 0
        driver.save_screenshot(str(tmp_path / "cut.png"))
