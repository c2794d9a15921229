"""The explorer in a real browser: headless chromium opens the page, moves a slider, the shape changes."""

import os
import shutil
import socket
import subprocess
import time

import numpy as np
import pytest


def _chromium() -> tuple[str, str]:
    """Paths of chromium and chromedriver, installing Debian's packages when they are missing and we may."""
    found = shutil.which("chromium"), shutil.which("chromedriver")
    if all(found):
        return found
    if os.geteuid() != 0 or not shutil.which("apt-get"):
        pytest.skip("chromium and chromedriver are not installed, and installing them needs root and apt-get")
    proc = subprocess.run(["apt-get", "install", "-y", "--no-install-recommends", "chromium", "chromium-driver"],
                          capture_output=True, text=True, timeout=900)
    found = shutil.which("chromium"), shutil.which("chromedriver")
    if proc.returncode or not all(found):
        pytest.skip(f"could not install chromium: apt-get exited {proc.returncode}: {proc.stderr.strip()[-300:]}")
    return found


@pytest.fixture(scope="module")
def browser():
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    chromium, driver = _chromium()
    opts = webdriver.ChromeOptions()
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1200,900",
                "--enable-unsafe-swiftshader", "--use-angle=swiftshader"):
        opts.add_argument(arg)
    opts.binary_location = chromium
    d = webdriver.Chrome(service=Service(driver), options=opts)
    yield d
    d.quit()


def _screen(d) -> np.ndarray:
    import io

    from matplotlib.image import imread

    return imread(io.BytesIO(d.get_screenshot_as_png()), format="png")[..., :3]


def test_moving_a_slider_in_the_browser_changes_the_shape(tiny, tmp_path, browser):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    from hearshape.explorer import Explorer

    data, model, _ = tiny
    ex = Explorer(model, {"a": data.evals["test"][0], "b": data.evals["test"][1]}, out_dir=tmp_path)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = ex.serve("127.0.0.1", port)
    try:
        browser.get(f"http://127.0.0.1:{port}/")
        deadline = time.time() + 60
        while len(sliders := browser.find_elements(By.CSS_SELECTOR, "[role=slider]")) < 1 + ex.k and time.time() < deadline:
            time.sleep(0.5)
        assert len(sliders) == 1 + ex.k, f"the page shows {len(sliders)} sliders"  # interpolate + one per eigenvalue
        time.sleep(2)  # let the mesh arrive and render
        before_img, before = _screen(browser), ex.verts.copy()
        slider = sliders[1]  # lambda 1
        browser.execute_script("arguments[0].scrollIntoView(true);", slider)
        slider.click()
        for _ in range(30):
            slider.send_keys(Keys.ARROW_RIGHT)
        deadline = time.time() + 20
        while ex.factors[0] < 1.1 and time.time() < deadline:
            time.sleep(0.2)
        time.sleep(2)
        after_img = _screen(browser)
        assert ex.factors[0] > 1.1, ex.factors[:3]  # the server saw the slider move
        assert not np.allclose(ex.verts, before)  # and recovered another shape
        scene = slice(0, int(0.6 * after_img.shape[1]))  # the 3D view, left of the control panel
        changed = np.abs(after_img[:, scene] - before_img[:, scene]).sum(-1) > 0.1
        assert changed.mean() > 1e-4, changed.mean()  # the drawn shape differs
    finally:
        server.stop()
