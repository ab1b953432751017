#!/usr/bin/python3
"""The animation page in a real browser: headless Chromium from Debian's packages
(`chromium`, `chromium-driver`) driven by Selenium (`python3-selenium`).

Usage: test_animation.py FIG5_PAGE [OTHER_PAGE ...]

FIG5_PAGE is `colift simulate fig5 --animate`'s animation.html (the checks at 22 s know
that fig5's saturated LQR has lost the ball there and the MPC has not); every other page is
checked for loading without a console error. Skips, saying why, only where no browser, no
driver or no Selenium is installed. Ends with the line `N passed, N failed`.
"""

import base64
import os
import shutil
import sys
import tempfile
import time
import traceback

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"


def skip(why):
    print(f"SKIPPED: browser tests: {why} (install with: apt-get install -y chromium chromium-driver python3-selenium)")
    sys.exit(0)


missing = [p for p in (CHROMIUM, CHROMEDRIVER) if not os.path.exists(p)]
if missing:
    skip("not installed: " + ", ".join(missing))
try:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
except ImportError as e:
    skip(f"Selenium is not importable by {sys.executable}: {e}")


def browser(profile):
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for arg in [
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-dev-shm-usage",
        "--force-device-scale-factor=1",
        "--window-size=1300,1500",
        f"--user-data-dir={profile}",
    ]:
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=opts)


def console_errors(driver):
    return [e for e in driver.get_log("browser") if e.get("level") == "SEVERE"]


def load(driver, page):
    driver.get("file://" + os.path.abspath(page))
    for _ in range(100):
        if driver.execute_script("return typeof window.colift === 'object'"):
            return
        time.sleep(0.05)
    raise AssertionError(f"{page}: window.colift never appeared; console: {console_errors(driver)}")


def shot(driver, css):
    return driver.find_element(By.CSS_SELECTOR, css).screenshot_as_png


def slide_to(driver, t):
    """The slider moved to time t, as a drag ends: the value set and `input` fired."""
    driver.execute_script(
        "const s = document.getElementById('slider');"
        "s.value = String(arguments[0]); s.dispatchEvent(new Event('input', {bubbles: true}));",
        t,
    )


def wait_until(predicate, seconds, what):
    end = time.time() + seconds
    while time.time() < end:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out after {seconds} s waiting for {what}")


def expected_ball(scene, run, t):
    """The ball disc of `run` at time t, interpolated here independently of the page."""
    frames = scene["runs"][run]["frames"]
    k = max(i for i, f in enumerate(frames) if f["t"] <= t + 1e-9) if frames[0]["t"] <= t else 0
    disc = lambda f: next(s for s in f["shapes"] if s["k"] == "disc")
    a = disc(frames[k])
    if k + 1 >= len(frames) or t <= frames[k]["t"]:
        return a["c"], a["s"]
    b = disc(frames[k + 1])
    u = (t - frames[k]["t"]) / (frames[k + 1]["t"] - frames[k]["t"])
    return [a["c"][i] + (b["c"][i] - a["c"][i]) * u for i in range(2)], a["s"]


def canvas_pixel(driver, run, xy):
    return driver.execute_script(
        "const c = document.querySelectorAll('canvas.scene')[arguments[0]];"
        "return Array.from(c.getContext('2d').getImageData(Math.round(arguments[1]), Math.round(arguments[2]), 1, 1).data).slice(0, 3);",
        run,
        xy[0],
        xy[1],
    )


def test_loads_without_console_error(driver, page):
    load(driver, page)
    slide_to(driver, driver.execute_script("return colift.scene.t_end") / 2)
    errors = console_errors(driver)
    assert not errors, f"console errors: {errors}"
    runs = driver.execute_script("return colift.scene.runs.length")
    canvases = len(driver.find_elements(By.CSS_SELECTOR, "canvas.scene"))
    assert canvases == runs >= 1, (canvases, runs)
    html = open(page, encoding="utf-8").read().lower()
    assert "http://" not in html and "https://" not in html, "the page names a URL"


def test_play_changes_the_picture(driver, page):
    load(driver, page)
    assert driver.execute_script("return colift.time()") == 0
    before = shot(driver, "#panels")
    driver.find_element(By.ID, "play").click()
    wait_until(lambda: driver.execute_script("return colift.time()") > 1.0, 15, "the clock to pass 1 s")
    driver.find_element(By.ID, "play").click()  # pause
    assert not driver.execute_script("return colift.playing()")
    t = driver.execute_script("return colift.time()")
    time.sleep(0.3)
    assert driver.execute_script("return colift.time()") == t, "the clock moved while paused"
    after = shot(driver, "#panels")
    assert before != after, "the picture did not change when playing"
    assert not console_errors(driver)


def test_slider_draws_the_chosen_time(driver, page):
    load(driver, page)
    # A time reached by playing (between samples: the page interpolates), then paused.
    driver.find_element(By.ID, "play").click()
    wait_until(lambda: driver.execute_script("return colift.time()") > 0.7, 15, "the clock to pass 0.7 s")
    driver.find_element(By.ID, "play").click()
    t = driver.execute_script("return colift.time()")
    at_t = (shot(driver, "#panels"), shot(driver, "#plots"))
    slide_to(driver, 33.0)
    assert abs(driver.execute_script("return colift.time()") - 33.0) < 1e-9
    elsewhere = (shot(driver, "#panels"), shot(driver, "#plots"))
    assert elsewhere[0] != at_t[0] and elsewhere[1] != at_t[1], "moving the slider changed nothing"
    slide_to(driver, t)
    back = (shot(driver, "#panels"), shot(driver, "#plots"))
    assert back == at_t, "the slider at t does not draw what playing to t drew"
    # A real drag: clicking the slider at 3/4 of its width takes the clock near 3/4 of the end.
    slider = driver.find_element(By.ID, "slider")
    width = slider.size["width"]
    ActionChains(driver).move_to_element_with_offset(slider, int(width * 0.25), 0).click().perform()
    t_end = driver.execute_script("return colift.scene.t_end")
    got = driver.execute_script("return colift.time()")
    assert abs(got / t_end - 0.75) < 0.03, (got, t_end)
    assert not console_errors(driver)


def test_drawn_state_at_a_chosen_time(driver, page):
    """At 22.1 s (after z1 was set to 1.2 m at 20 s) the drawn ball is where the scene puts
    it, the MPC's blue on the beam, the saturated LQR's red off it (it fell at 21 s)."""
    load(driver, page)
    scene = driver.execute_script("return colift.scene")
    labels = [r["label"] for r in scene["runs"]]
    assert labels == ["mpc", "lqr-sat"], labels
    palette = {name: rgb for name, rgb, _ in scene["palette"]}
    t = 22.1
    slide_to(driver, t)
    styles = []
    for run in range(len(labels)):
        drawn = driver.execute_script("return colift.drawn(arguments[0]).find(s => s.k === 'disc')", run)
        centre, style = expected_ball(scene, run, t)
        assert drawn["s"] == style, (drawn, style)
        assert all(abs(drawn["c"][i] - centre[i]) < 1e-9 for i in range(2)), (drawn["c"], centre)
        xy = driver.execute_script("return colift.pixel(arguments[0], arguments[1])", run, centre)
        assert canvas_pixel(driver, run, xy) == palette[style], (labels[run], style)
        styles.append(style)
    assert styles == ["ball_on", "ball_off"], styles
    text = driver.find_element(By.ID, "clock").text
    assert text == "t = 22.10 s", text
    events = [e.text for e in driver.find_elements(By.CSS_SELECTOR, "button.event")]
    assert "20 s: z1 set to 1.2 m" in events, events


def test_tension_plot_where_the_plant_has_cables(driver, page):
    """A multibody plant's page plots its cable tensions (one series per cable, on the
    sample grid) as a fourth plot; a linear plant's page has none and three plots."""
    load(driver, page)
    scene = driver.execute_script("return colift.scene")
    plots = len(driver.find_elements(By.CSS_SELECTOR, "canvas.plot"))
    with_tension = [r for r in scene["runs"] if r["tension"]]
    if with_tension:
        drones = len(scene["runs"][0]["z"])
        for r in with_tension:
            assert len(r["tension"]) == drones, (r["label"], len(r["tension"]))
            assert all(len(c) == len(r["t"]) for c in r["tension"]), r["label"]
            assert all(v is not None for c in r["tension"] for v in c), r["label"]
        assert plots == 4, plots
    else:
        assert plots == 3, plots
    assert not console_errors(driver), console_errors(driver)


def main(pages):
    if not pages:
        print(__doc__)
        return 2
    tests = [(t, p) for p in pages for t in (test_loads_without_console_error, test_tension_plot_where_the_plant_has_cables)] + [
        (t, pages[0])
        for t in (test_play_changes_the_picture, test_slider_draws_the_chosen_time, test_drawn_state_at_a_chosen_time)
    ]
    profile = tempfile.mkdtemp(prefix="colift-chromium-")
    passed = failed = 0
    try:
        driver = browser(profile)
        try:
            for test, page in tests:
                name = f"{test.__name__} [{os.path.basename(os.path.dirname(page))}]"
                try:
                    test(driver, page)
                    passed += 1
                    print(f"ok     {name}")
                except Exception:
                    failed += 1
                    print(f"FAILED {name}")
                    traceback.print_exc()
                    path = os.path.join(tempfile.gettempdir(), f"colift-{test.__name__}.png")
                    try:
                        with open(path, "wb") as f:
                            f.write(base64.b64decode(driver.get_screenshot_as_base64()))
                        print(f"       screenshot: {path}")
                    except Exception:
                        pass
        finally:
            driver.quit()
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
