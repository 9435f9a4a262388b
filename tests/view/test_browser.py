"""The viewer in a real browser: Debian's headless Chromium (software WebGL) driven by Selenium.

Skips where selenium, chromium or chromedriver is missing (CI installs them: .ci/run)."""

import io
import re
import shutil
import time

import numpy as np
import pytest

from o3dface.view.html import write_html
from o3dface.view.server import ViewServer

from .conftest import CUT, SKIPPED, T, make_take

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")


@pytest.fixture(scope="module")
def browser():
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is needed (pip install selenium)")
    if not (CHROMIUM and DRIVER):
        pytest.skip("no chromium / chromedriver on PATH (Debian: apt-get install chromium chromium-driver)")
    from selenium.webdriver.chrome.service import Service

    o = webdriver.ChromeOptions()
    o.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--use-gl=angle", "--use-angle=swiftshader",
              "--enable-unsafe-swiftshader", "--window-size=1200,700"):
        o.add_argument(a)
    o.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    d = webdriver.Chrome(service=Service(DRIVER), options=o)
    yield d
    d.quit()


def load(d, url):
    d.get("about:blank")
    d.get_log("browser")                                   # forget the last page's messages
    d.get(url)
    t0 = time.time()
    while not d.execute_script("return !!(window.o3dview && window.o3dview.ready)"):
        assert time.time() - t0 < 60, "the page did not get ready in 60 s"
        time.sleep(0.2)


def errors(d):
    return [e["message"] for e in d.get_log("browser") if e["level"] == "SEVERE"]


def canvases(d):
    """One (h, w, 3) uint8 picture per view, as drawn now."""
    from PIL import Image

    d.execute_script("window.o3dview.views.forEach(v => v.render())")
    out = []
    for el in d.find_elements("css selector", ".cell canvas"):
        out.append(np.asarray(Image.open(io.BytesIO(el.screenshot_as_png)).convert("RGB")).astype(np.int16))
    return out


def frame(d, i):
    d.execute_script(f"window.o3dview.setFrame({i})")
    return canvases(d)


def check_page(d, n_views=2):
    assert errors(d) == []
    assert d.find_element("id", "error").text == ""
    assert d.execute_script("return window.o3dview.views.map(v => v.picks.length)") == [38] * n_views
    first, mid = frame(d, 0), frame(d, T // 2)
    assert len(first) == n_views
    for a, b in zip(first, mid):
        assert a.reshape(-1, 3).std(axis=0).max() > 20                    # drawn, not one flat colour
        moved = (np.abs(a - b).max(axis=2) > 30).mean()
        assert moved > 0.002, f"only {moved:.4%} of the pixels changed between frames 0 and {T // 2}"
    # the status strip: the skipped frame is red and the status line says why
    d.execute_script(f"window.o3dview.setFrame({SKIPPED})")
    assert f"skipped: no face" in d.find_element("id", "status").text
    rgb = d.execute_script(f"""const c = document.getElementById('strip');
        const x = Math.floor(({SKIPPED} + 0.25) * c.width / {T}), y = Math.floor(c.height / 2);
        return Array.from(c.getContext('2d').getImageData(x, y, 1, 1).data.slice(0, 3));""")
    assert rgb == [217, 83, 79]                                            # skipped
    rgb = d.execute_script(f"""const c = document.getElementById('strip');
        return Array.from(c.getContext('2d').getImageData(Math.floor({CUT} * c.width / {T}), 1, 1, 1).data.slice(0, 3));""")
    assert rgb == [255, 255, 255]                                          # the cut
    d.execute_script(f"window.o3dview.setFrame({CUT})")
    assert "shot 1" in d.find_element("id", "status").text and "cut" in d.find_element("id", "status").text
    assert errors(d) == []


def test_served_page(browser, take):
    srv = ViewServer(take).start()
    try:
        load(browser, srv.url)
        check_page(browser)
        browser.execute_script("window.o3dview.setFrame(0); window.o3dview.togglePlay(true)")
        time.sleep(1.0)
        assert browser.execute_script("return window.o3dview.state.i") > 0          # play moves the timeline
        browser.execute_script("window.o3dview.togglePlay(false); window.o3dview.setFrame(3)")
        before = canvases(browser)
        browser.find_element("id", "wire").click()                            # the toggles redraw
        wired = canvases(browser)
        browser.find_element("id", "wire").click()
        browser.find_element("id", "markers").click()
        plain = canvases(browser)
        for a, b, c in zip(before, wired, plain):
            assert (np.abs(a - b).max(axis=2) > 30).mean() > 0.01                # lines, not surfaces
            cyan = lambda im: ((im[..., 0] < 80) & (im[..., 1] > 170) & (im[..., 2] > 220)).sum()
            assert cyan(a) > 50 and cyan(c) == 0                                # the 38 drawn, then hidden
    finally:
        srv.stop()


def test_single_html_file(browser, take, tmp_path):
    out = tmp_path / "take.html"
    size, dropped = write_html(take, out)
    assert dropped == [] and size == out.stat().st_size
    html = out.read_text()
    assert re.findall(r'(?:src|href)="(?!data:)', html) == []              # nothing to fetch
    load(browser, out.as_uri())
    check_page(browser)


def test_a_corrupt_glb_is_reported_and_the_rest_shown(browser, take):
    (take / "face" / "face.glb").write_bytes(b"glTF\x02\x00\x00\x00garbage")
    srv = ViewServer(take).start()
    try:
        load(browser, srv.url)
        assert "face/face.glb: not a readable glTF" in browser.find_element("id", "error").text
        assert len(canvases(browser)) == 1                                  # the source is still there
    finally:
        srv.stop()


def test_live_take_shows_new_frames(browser, tmp_path):
    """A take still being written: the status strip grows as its chunks appear."""
    t = tmp_path / "live"
    (t / ".o3dface-partial").mkdir(parents=True)
    chunk = dict(ok=np.array([True, False]), reason=np.array(["", "no face"]))
    np.savez(t / ".o3dface-partial" / "track-0000000.npz", index=np.arange(2), timestamp=np.arange(2) / 30, **chunk)
    srv = ViewServer(t).start()
    try:
        load(browser, srv.url)
        assert browser.execute_script("return window.o3dview.frameCount()") == 2
        np.savez(t / ".o3dface-partial" / "track-0000002.npz", index=np.arange(2, 4), timestamp=np.arange(2, 4) / 30,
                 **chunk)
        t0 = time.time()
        while browser.execute_script("return window.o3dview.frameCount()") != 4:
            assert time.time() - t0 < 15, "the page did not pick up the new frames"
            time.sleep(0.3)
        make_take(t)                                    # the run ends: the page reloads with its characters
        t0 = time.time()
        while browser.execute_script("return !!(window.o3dview && window.o3dview.ready && window.o3dview.views.length)") is not True:
            assert time.time() - t0 < 30, "the page did not load the finished take"
            time.sleep(0.3)
        assert errors(browser) == []
    finally:
        srv.stop()


@pytest.mark.slow
def test_a_retargeted_multi_part_textured_character(browser, tmp_path):
    """A real take (`o3dface retarget`) onto the ICT test character (17 parts, textured), served
    and as one file: performer and character drawn, moving, the 38 on both, no console errors."""
    from pathlib import Path

    from o3dface import cli
    from o3dface.capture.landmarks import write_landmark_stream
    from o3dface.tracking import canonical_mesh

    assets = Path(__file__).resolve().parents[1] / "assets"
    V, _ = canonical_mesh()
    low = np.clip((V[:, 1].max() - V[:, 1]) / np.ptp(V[:, 1]) - 0.55, 0, None) / 0.45      # 0 above the nose
    cam = np.diag([1.0, -1.0, -1.0])
    drop = np.r_[np.zeros(12), 10.0 * np.sin(np.linspace(0, np.pi, 12))]                   # the jaw opens 10 mm
    write_landmark_stream(tmp_path / "rec.npz", np.stack([(V - np.outer(low * a, [0, 1, 0])) @ cam.T + [0, 0, 550]
                                                          for a in drop]), fps=30.0)
    out = tmp_path / "take"
    assert cli.main(["retarget", "--recording", str(tmp_path / "rec.npz"), "--target", str(assets / "ict_character.glb"),
                     "--correspondences", str(assets / "ict_character.correspondences.json"), "--out", str(out),
                     "--no-filter", "--quiet"]) == 0
    srv = ViewServer(out).start()
    try:
        load(browser, srv.url)
        assert errors(browser) == [] and browser.find_element("id", "error").text == ""
        assert browser.execute_script("return window.o3dview.views.map(v => v.picks.length)") == [38, 38]
        a, b = frame(browser, 0), frame(browser, 17)
        for x, y in zip(a, b):
            assert x.reshape(-1, 3).std(axis=0).max() > 20 and (np.abs(x - y).max(axis=2) > 30).mean() > 0.002
        skin = a[1][a[1].shape[0] // 3, a[1].shape[1] // 2]
        assert skin[0] > skin[2] + 20                                          # the skin texture, not grey
    finally:
        srv.stop()
    write_html(out, tmp_path / "t.html")
    load(browser, (tmp_path / "t.html").as_uri())
    assert errors(browser) == [] and len(canvases(browser)) == 2
