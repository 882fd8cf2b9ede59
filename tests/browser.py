"""Headless Chromium for the landmark editor's tests and benchmark (Debian's chromium and chromium-driver,
driven by Selenium); nothing here downloads a browser."""

from __future__ import annotations

import shutil
import time

import pytest


def browser():
    """A headless Chromium with software WebGL; skips the test where Chromium or Selenium is missing."""
    chromium, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if not chromium or not driver:
        pytest.skip(
            "Debian's chromium and chromium-driver are missing: apt-get install chromium chromium-driver"
        )
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.options import Options
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.skip("selenium is not installed: pip install -e .[dev]")
    options = Options()
    options.binary_location = chromium
    # headless, software WebGL, and no background connections (the machine's network is closed)
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
                 "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--window-size=1200,800"):  # fmt: skip
        options.add_argument(flag)
    return webdriver.Chrome(options=options, service=Service(driver))


def wait_for(driver, script: str, timeout: float = 60.0):
    """The script's first truthy value, polled every 50 ms."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = driver.execute_script(script)
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for: {script}")


def drag_point(driver, index: int, pixels: int) -> None:
    """Drag the editor's point ``index`` ``pixels`` to the right on screen, in five steps of 50 ms."""
    from selenium.webdriver.common.action_chains import ActionChains

    x, y = driver.execute_script(f"return window.editor.screenOf({index})")
    canvas = driver.find_element("css selector", "canvas")
    left, top = driver.execute_script(
        "const r = arguments[0].getBoundingClientRect(); return [r.left, r.top]", canvas
    )
    actions = ActionChains(driver, duration=50)  # ms per pointer move (Selenium's default: 250)
    actions.move_to_element_with_offset(canvas, 0, 0).perform()  # the canvas centre: offsets start there
    width, height = canvas.size["width"], canvas.size["height"]
    start = (round(x - left - width / 2), round(y - top - height / 2))
    actions.move_to_element_with_offset(canvas, *start).click_and_hold()
    for step in range(1, 6):
        actions.move_to_element_with_offset(canvas, start[0] + pixels * step // 5, start[1])
    actions.release().perform()
    # the page casts each move on the server: the drag is over when the page says so
    wait_for(driver, "return document.getElementById('status').textContent === 'edited (not saved)'")
