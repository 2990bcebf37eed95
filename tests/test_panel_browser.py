"""The browser panel in a real browser: headless Chromium (Debian's package, driven by
Selenium through its chromedriver) against a running graph and its bridge."""
import io
import time

import numpy as np
import pytest
from PIL import Image
from rcl_interfaces.srv import GetParameters

from bridge_graph import chromium_paths, open_browser, panel_stats, start_graph
from contibot_msgs.msg import PlantStatus
from graph import call, wait_for

if None in chromium_paths():
    pytest.skip("Chromium and chromedriver are not installed and could not be: run "
                "./scripts/setup.sh --with-browser (as root, apt-get install chromium chromium-driver)",
                allow_module_level=True)


def manager_active(probe) -> str:
    answer = call(probe, GetParameters, "controller_manager/get_parameters",
                  GetParameters.Request(names=["active_controller"]))
    return answer.values[0].string_value


def region(png: bytes, rect: dict) -> np.ndarray:
    """The pixels of an element's rectangle in a screenshot (RGB)."""
    image = Image.open(io.BytesIO(png)).convert("RGB")
    x, y, w, h = (round(rect[k]) for k in ("x", "y", "width", "height"))
    return np.asarray(image.crop((x, y, x + w, y + h)), dtype=np.int16)


def test_panel_shows_the_moving_arm_and_switches_to_smc(procs, probe, tmp_path):
    status = probe.collect(PlantStatus, "status")
    urls = start_graph(procs, 200.0, scene_rate=30.0)
    wait_for(lambda: status and status[-1][1].sim_time > 0.5, 60, "the plant to run")
    driver = open_browser()
    try:
        driver.get(urls["panel"])
        wait_for(lambda: panel_stats(driver).get("scenes", 0) > 30 and
                 panel_stats(driver).get("active") == "pd", 30, "the panel to draw scenes and show pd")
        arm = driver.find_element("id", "arm").rect
        first = driver.get_screenshot_as_png()
        time.sleep(1.0)
        second = driver.get_screenshot_as_png()
        for name, png in (("panel_1.png", first), ("panel_2.png", second)):
            (tmp_path / name).write_bytes(png)
        changed = np.any(region(first, arm) != region(second, arm), axis=2).mean()
        print(f"arm region {arm['width']}x{arm['height']} px: {100 * changed:.2f} % of pixels changed in 1 s")
        assert changed > 0.002, "the arm did not move between the two screenshots"

        # (Clicked again while the manager refuses smc: it takes a controller only once that
        # one has answered a state, which a just-started graph may not have yet.)
        for attempt in range(5):
            driver.find_element("id", "ctl-smc").click()
            try:
                wait_for(lambda: manager_active(probe) == "smc", 3, "the manager's active_controller to be smc")
                break
            except AssertionError:
                if attempt == 4:
                    raise AssertionError(f"smc refused: {driver.find_element('id', 'message').text}") from None
        wait_for(lambda: "active" in driver.find_element("id", "ctl-smc").get_attribute("class"), 10,
                 "the smc button to show it is active")
        wait_for(lambda: "smc" in driver.find_element("id", "switch").text, 10, "the last switch")
        print("last switch:", driver.find_element("id", "switch").text,
              "gap", driver.find_element("id", "gap").text, "largest step", driver.find_element("id", "jump").text)

        driver.find_element("id", "pause").click()
        wait_for(lambda: status[-1][1].paused, 10, "the plant to pause")
        wait_for(lambda: driver.find_element("id", "running").text == "paused", 10, "the panel to say paused")
        driver.find_element("id", "resume").click()
        wait_for(lambda: not status[-1][1].paused, 10, "the plant to resume")
        (tmp_path / "panel_smc.png").write_bytes(driver.get_screenshot_as_png())
        stats = panel_stats(driver)
        print(f"panel: {stats['fps']:.0f} animation frames/s, {stats['draws']} scene draws; "
              f"screenshots in {tmp_path}")
        problems = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
        assert not problems, problems
    finally:
        driver.quit()
