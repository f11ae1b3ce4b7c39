"""`gebt replay` in a real headless browser (Debian's chromium through selenium and the system chromedriver):
the page loads offline with no console error, and stepping the slider or pressing play changes the readout,
the highlighted tree nodes and the drone marker, to exactly what the flight recorded at that tick."""

import re
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.webdriver.common.keys import Keys
from selenium.webdriver.support.ui import WebDriverWait

from gebt import trees as T
from gebt.views.replay import PAD, SCALE, map_scale
from gebt.sim.simulation import fly
from gebt.tasks.navigation import START_RADIUS, nine_rooms
from gebt.world import random_room
from helpers import require, run
from test_compile import ODD  # a tree with empty composites

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--window-size=1400,1000"]


BROWSER = "install Debian's chromium and chromium-driver (apt-get install chromium chromium-driver) to run the browser tests"


@pytest.fixture(scope="module")
def browser():
    options = webdriver.ChromeOptions()
    options.binary_location = require("chromium", "chromium-browser", install=BROWSER)
    profile = tempfile.mkdtemp(prefix="gebt-chromium-")
    for flag in CHROMIUM_FLAGS + [f"--user-data-dir={profile}"]:
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    # the system chromedriver, named explicitly, so selenium never looks for (or downloads) a driver
    driver = webdriver.Chrome(service=Service(require("chromedriver", install=BROWSER)), options=options)
    yield driver
    driver.quit()
    shutil.rmtree(profile, ignore_errors=True)


def errors(driver):
    return [e for e in driver.get_log("browser") if e["level"] in ("SEVERE", "ERROR")]


def set_tick(driver, k):
    driver.execute_script("const s = document.getElementById('tick'); s.value = String(arguments[0]);"
                          "s.dispatchEvent(new Event('input'));", k)


def panel_state(driver, index):
    panel = driver.find_element(By.CSS_SELECTOR, f'.panel[data-index="{index}"]')
    cells = {c.get_attribute("data-field"): c.text for c in panel.find_elements(By.CSS_SELECTOR, "[data-field]")}
    nodes = [n.get_attribute("class") for n in panel.find_elements(By.CSS_SELECTOR, ".node")]
    drone = panel.find_element(By.CSS_SELECTOR, ".drone").get_attribute("transform")
    return cells, nodes, drone


def expected_classes(ep, k):
    tr = ep.trace
    active, i = set(), int(tr.writer[k])
    parents, open_ = [], []
    for j, (_, d) in enumerate(T.walk(tr.tree)):
        del open_[d:]
        parents.append(open_[-1] if open_ else -1)
        open_.append(j)
    while i >= 0:
        active.add(i)
        i = parents[i]
    letters = "-SF"
    kinds = [type(node).__name__.lower() for node, _ in T.walk(tr.tree)]
    return [{"node", kinds[j], f"s-{letters[s]}"} | ({"active"} if j in active else set())
            for j, s in enumerate(tr.status[k].tolist())]


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    folder = tmp_path_factory.mktemp("replay")
    (folder / "odd.bt").write_text(T.format_tree(ODD))
    out = folder / "replay.html"
    r = run("replay", "baseline", "sgba:start=forward", folder / "odd.bt", "--map-seed", 3, "--duration", 20,
            "-o", out)
    assert r.exit_code == 0, r.output
    return out


def test_the_page_is_offline_and_loads_without_console_errors(browser, page):
    text = page.read_text()
    assert not re.search(r"(src|href)\s*=", text) and "http://" not in text and "https://" not in text
    browser.get(page.as_uri())
    assert errors(browser) == []
    assert browser.execute_script("return performance.getEntriesByType('resource').length") == 0
    assert len(browser.find_elements(By.CSS_SELECTOR, ".panel")) == 3
    assert browser.find_element(By.ID, "tick").get_attribute("max") == "399"


def test_stepping_the_slider_shows_the_recorded_tick(browser, page):
    browser.get(page.as_uri())
    ep = fly("baseline", 3, duration=20.0, trace=True)
    m = random_room(3)
    before = panel_state(browser, 0)
    # one step with the keyboard, as a user does
    slider = browser.find_element(By.ID, "tick")
    slider.send_keys(Keys.RIGHT)
    assert slider.get_attribute("value") == "1"
    for k in (1, 137, 399):
        set_tick(browser, k)
        cells, nodes, drone = panel_state(browser, 0)
        assert cells["front"] == f"{ep['front_noisy'][k]:.3f}"
        assert float(cells["yaw"].split()[0]) == pytest.approx(ep["cmd_r"][k], abs=5e-4)
        assert cells["label"] == ep.labels["action"][int(ep["action"][k])]
        assert [set(c.split()) for c in nodes] == expected_classes(ep, k)
        x, y = (float(v) for v in re.match(r"translate\(([-\d.]+),([-\d.]+)\)", drone).groups())
        assert x == pytest.approx(PAD + ep["x"][k] * SCALE, abs=0.06)
        assert y == pytest.approx(PAD + (m.height - ep["y"][k]) * SCALE, abs=0.06)
    after = panel_state(browser, 0)
    assert after[0]["front"] != before[0]["front"] and after[1] != before[1] and after[2] != before[2]
    # the sgba panel shows its state
    sg = fly("sgba:start=forward", 3, duration=20.0, trace=True)
    assert panel_state(browser, 1)[0]["label"] == sg.labels["state"][int(sg["state"][399])]
    assert errors(browser) == []


def test_play_advances_the_slider(browser, page):
    browser.get(page.as_uri())
    browser.find_element(By.ID, "play").click()
    WebDriverWait(browser, 60).until(lambda d: int(d.find_element(By.ID, "tick").get_attribute("value")) > 0)
    browser.find_element(By.ID, "play").click()  # pause
    assert panel_state(browser, 2)[2] != "translate(0,0)"
    assert errors(browser) == []


def test_replay_refuses_bad_input_without_writing(tmp_path):
    for args, reason in [(["baseline", "-o", tmp_path / "r.png"], "name it .html"),
                         (["baseline", "--map-seed", 1, "--map", tmp_path / "m.json", "-o", tmp_path / "r.html"],
                          "choose one of --map-seed and --map"),
                         (["nosuch.bt", "-o", tmp_path / "r.html"], "no such controller file"),
                         (["baseline", "--duration", -1, "-o", tmp_path / "r.html"], "--duration': -1.0 is not in the range")]:
        r = run("replay", *args)
        assert r.exit_code == 2 and r.output.startswith("error: ") and reason in r.output, r.output
    assert list(Path(tmp_path).iterdir()) == []


def _rect(driver, element):
    return driver.execute_script("const r = arguments[0].getBoundingClientRect();"
                                 "return [r.left, r.top, r.right, r.bottom];", element)


@pytest.mark.parametrize("task", ["wall-following", "navigation"])
def test_the_report_embeds_the_replay_whole(browser, tmp_path, task):
    from test_compare import _fake_run

    rundir = _fake_run(tmp_path / "myrun")
    config = rundir / "config.toml"
    config.write_text(config.read_text().replace('task = "wall-following"', f'task = "{task}"'))
    r = run("report", rundir, "--maps", 2, "--resamples", 200, "--duration", 5)
    assert r.exit_code == 0, r.output
    browser.get((rundir / "report.html").as_uri())
    frame = browser.find_element(By.CSS_SELECTOR, "iframe.replay")

    def heights(driver):
        outer = driver.execute_script("return arguments[0].clientHeight", frame)
        driver.switch_to.frame(frame)
        try:
            inner = driver.execute_script("const e = document.documentElement;"
                                          "return [e.getBoundingClientRect().height, e.scrollWidth, e.clientWidth]")
        finally:
            driver.switch_to.default_content()
        return (outer, inner) if abs(outer - inner[0]) <= 3 else False

    # the frame takes the height its page reports, so the whole replay shows with no scroll bar of its own
    outer, (_, scroll_width, width) = WebDriverWait(browser, 10).until(heights)
    assert scroll_width <= width  # and no part of it is clipped at the side
    browser.switch_to.frame(frame)
    try:
        assert len(browser.find_elements(By.CSS_SELECTOR, ".panel")) == 3
        for m in browser.find_elements(By.CSS_SELECTOR, ".map"):
            left, top, right, bottom = _rect(browser, m)
            assert 0 <= left and right <= width and bottom <= outer
        before = panel_state(browser, 2)
        set_tick(browser, 99)
        assert panel_state(browser, 2) != before
    finally:
        browser.switch_to.default_content()
    assert errors(browser) == []


# the navigation page: baseline finds the start on map 34 in 120 s (half time 60 s; at 87.85 s), sgba does not;
# neither crashes (a flight that crashes ends, and its panel has no drone after that)
NAV_SEED, NAV_DURATION = 34, 120.0  # a map where the baseline finds the start and SGBA does not


@pytest.fixture(scope="module")
def navigation_page(tmp_path_factory):
    out = tmp_path_factory.mktemp("replay") / "navigation.html"
    r = run("replay", "baseline", "sgba", "--task", "navigation", "--map-seed", NAV_SEED, "--duration",
            NAV_DURATION, "-o", out)
    assert r.exit_code == 0, r.output
    return out


def test_the_navigation_replay_shows_both_flights_on_the_first_screen(browser, navigation_page):
    browser.set_window_size(1400, 1000)
    browser.get(navigation_page.as_uri())
    assert errors(browser) == []
    width, height = browser.execute_script("return [window.innerWidth, window.innerHeight]")
    boxes = []
    for i in (0, 1):
        panel = browser.find_element(By.CSS_SELECTOR, f'.panel[data-index="{i}"]')
        for part in (".map", ".readout"):
            left, top, right, bottom = _rect(browser, panel.find_element(By.CSS_SELECTOR, part))
            assert 0 <= left and right <= width and 0 <= top and bottom <= height, (i, part)
        boxes.append(_rect(browser, panel.find_element(By.CSS_SELECTOR, ".map")))
    (l0, t0, r0, b0), (l1, t1, r1, b1) = boxes
    assert r0 <= l1 and abs(t0 - t1) < 1  # side by side, at one height
    assert r0 - l0 >= 300 and r0 - l0 == pytest.approx(r1 - l1, abs=1)  # as large as each other, and legible
    # the map shows the start, its 0.3 m circle, the beacon, every doorway and the room numbers
    m, scale = nine_rooms(NAV_SEED), map_scale(nine_rooms(NAV_SEED))
    panel = browser.find_element(By.CSS_SELECTOR, '.panel[data-index="0"]')
    for part in (".start", ".beacon"):
        assert panel.find_element(By.CSS_SELECTOR, part).get_attribute("transform").startswith(
            f"translate({PAD + m.start[0] * scale:.1f},{PAD + (m.height - m.start[1]) * scale:.1f})")
    assert float(panel.find_element(By.CSS_SELECTOR, ".home").get_attribute("r")) == pytest.approx(
        START_RADIUS * scale, abs=0.06)
    assert len(panel.find_elements(By.CSS_SELECTOR, ".doorway")) == len(m.rooms.doorways)
    assert [t.text for t in panel.find_elements(By.CSS_SELECTOR, ".room")] == [str(r) for r in range(9)]


def test_the_navigation_replay_shows_the_recorded_flight_its_phase_and_when_it_found_the_start(
        browser, navigation_page):
    browser.get(navigation_page.as_uri())
    m = nine_rooms(NAV_SEED)
    scale = map_scale(m)
    eps = [fly(c, NAV_SEED, task="navigation", duration=NAV_DURATION, trace=True) for c in ("baseline", "sgba")]
    found = round(eps[0].metrics["start_found_time"] / 0.05)
    assert eps[1].metrics["start_found_time"] is None and 1200 < found < 2399
    marks = {b.get_attribute("class"): b for b in browser.find_elements(By.CSS_SELECTOR, ".mark")}
    assert marks["mark half"].get_attribute("data-tick") == "1200" and "return from t = 60 s" in marks["mark half"].text
    assert marks["mark found"].get_attribute("data-tick") == str(found)
    assert marks["mark found"].text == "baseline found the start"
    for k in (0, 137, 1199, 1200, found - 1, found, 2399):
        set_tick(browser, k)
        for i, ep in enumerate(eps):
            cells, nodes, drone = panel_state(browser, i)
            x, y = (float(v) for v in re.match(r"translate\(([-\d.]+),([-\d.]+)\)", drone).groups())
            assert x == pytest.approx(PAD + ep["x"][k] * scale, abs=0.06)
            assert y == pytest.approx(PAD + (m.height - ep["y"][k]) * scale, abs=0.06)
            for sensor in ("front", "d_right", "rssi_direction", "wall_direction"):
                noisy = sensor + "_noisy" if sensor == "front" else sensor
                if sensor == "d_right":
                    from gebt.sim.trace import episode_sensor_rows

                    value = episode_sensor_rows(ep, "navigation")[k, 4]
                else:
                    value = ep[noisy][k]
                assert float(cells[sensor]) == pytest.approx(value, abs=5e-4), (k, i, sensor)
            assert cells["rssi"] == f"{ep['rssi'][k]:.1f} dBm"
            assert cells["phase"] == ("returning" if k >= 1200 else "exploring")
            home = np.hypot(ep["x"][k] - m.start[0], ep["y"][k] - m.start[1])
            assert float(cells["home"].split()[0]) == pytest.approx(home, abs=0.006)
            assert cells["room"] == str(int(m.rooms.room_of(ep["x"][k], ep["y"][k])))
            if i == 1:
                assert cells["found"] == "no"
            else:
                assert cells["found"] == (f"at t = {found * 0.05:.2f} s" if k >= found else "not yet")
                diamond = browser.find_element(By.CSS_SELECTOR, '.panel[data-index="0"] .found')
                assert diamond.is_displayed() == (k >= found)
    # the mark under the slider jumps to the moment
    marks["mark found"].click()
    assert browser.find_element(By.ID, "tick").get_attribute("value") == str(found)
    assert panel_state(browser, 0)[0]["found"] == f"at t = {found * 0.05:.2f} s"
    assert errors(browser) == []
