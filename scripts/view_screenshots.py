"""Screenshots of `o3dface view` for docs/view.md, in headless Chromium (software WebGL).

    python scripts/view_screenshots.py URL OUT.png [--frame N] [--turn DEGREES]

URL: a served take (o3dface view TAKE) or a file:// single-file page (--html). Prints the
status line of the frame shown and any console errors (exit 1 if there are some)."""

import argparse
import math
import shutil
import sys
import time

from selenium import webdriver
from selenium.webdriver.chrome.service import Service


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("url")
    ap.add_argument("out")
    ap.add_argument("--frame", type=int, default=0)
    ap.add_argument("--turn", type=float, default=0.0, help="orbit the (linked) cameras by this many degrees")
    ap.add_argument("--size", default="1400,660")
    a = ap.parse_args()
    o = webdriver.ChromeOptions()
    o.binary_location = shutil.which("chromium")
    for arg in ("--headless=new", "--no-sandbox", "--use-gl=angle", "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader", f"--window-size={a.size}"):
        o.add_argument(arg)
    o.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    d = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=o)
    try:
        d.get(a.url)
        t0 = time.time()
        while not d.execute_script("return !!(window.o3dview && window.o3dview.ready)"):
            if time.time() - t0 > 120:
                sys.exit("the page did not get ready in 120 s")
            time.sleep(0.3)
        r = math.radians(a.turn)
        d.execute_script(f"""const v = window.o3dview.views[0]; if (v) {{
            const o = v.camera.position.clone().sub(v.orbit.target);
            o.applyAxisAngle(new v.camera.up.constructor(0, 1, 0), {r});
            v.camera.position.copy(v.orbit.target).add(o); v.orbit.update(); }}
            window.o3dview.setFrame({a.frame});""")
        time.sleep(1.0)
        d.save_screenshot(a.out)
        print(d.find_element("id", "status").text)
        errors = [e["message"] for e in d.get_log("browser") if e["level"] == "SEVERE"]
        for e in errors:
            print("console error:", e)
        return 1 if errors else 0
    finally:
        d.quit()


if __name__ == "__main__":
    sys.exit(main())
