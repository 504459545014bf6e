"""``nnbc explore`` in a real browser: headless Chromium (Debian ``chromium`` +
``chromium-driver``, driven by Selenium) opens the page served on 127.0.0.1, drags a
slider, waits for the redraw and checks the screenshots and the console.

Needs ``pip install '.[explore]' selenium`` and the browser: ``.ci/install-system browser``
(``apt-get install -y chromium chromium-driver``).  ``NNBC_EXPLORE_SCREENSHOT=PATH``
also copies the screenshot taken after the move to PATH (docs/figures/explore.png).
"""

from __future__ import annotations

import io
import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("bokeh", reason="pip install '.[explore]' (bokeh) to run the page")
pytest.importorskip("tomli_w", reason="pip install '.[explore]' (tomli-w)")
webdriver = pytest.importorskip("selenium.webdriver",
                                reason="pip install selenium to drive the browser")
Image = pytest.importorskip("PIL.Image", reason="pip install pillow to read screenshots")

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(
    not (CHROMIUM and DRIVER),
    reason="headless Chromium absent: run .ci/install-system browser "
           "(apt-get install -y chromium chromium-driver)")

SRC = Path(__file__).resolve().parents[2] / "src"

#: JS: the first element matching ``sel`` in the shadow root that also holds a label with
#: ``text`` (Bokeh 3 renders each widget in its own shadow DOM).
FIND = """
const [sel, text] = arguments;
function roots(r, out) {
  out.push(r);
  for (const el of r.querySelectorAll('*')) if (el.shadowRoot) roots(el.shadowRoot, out);
  return out;
}
for (const r of roots(document, [])) {
  const labels = [...r.querySelectorAll('label, .bk-slider-title, .noUi-target')];
  if (labels.some(l => (l.textContent || '').includes(text))) {
    const hit = r.querySelector(sel);
    if (hit) return hit;
  }
}
return null;
"""
#: JS: the button whose text contains ``arguments[0]``, in any shadow root.
BUTTON = """
function roots(r, out) {
  out.push(r);
  for (const el of r.querySelectorAll('*')) if (el.shadowRoot) roots(el.shadowRoot, out);
  return out;
}
for (const r of roots(document, []))
  for (const b of r.querySelectorAll('button'))
    if ((b.textContent || '').includes(arguments[0])) return b;
return null;
"""
MODEL = "return Bokeh.documents.length ? Bokeh.documents[0].get_model_by_name(arguments[0]) " \
        "&& Bokeh.documents[0].get_model_by_name(arguments[0])[arguments[1]] : null;"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    port = _free_port()
    out = tmp_path_factory.mktemp("explore-out")
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    proc = subprocess.Popen([sys.executable, "-m", "nnbc", "explore", "--port", str(port),
                             "--no-browser", "--out", str(out)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    url = f"http://127.0.0.1:{port}/"
    try:
        deadline = time.monotonic() + 90
        while True:
            if proc.poll() is not None:
                raise AssertionError(f"server exited: {proc.stderr.read()}")
            try:
                with urllib.request.urlopen(url, timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if time.monotonic() > deadline:
                raise AssertionError("server did not answer within 90 s")
            time.sleep(0.3)
        yield url, port, proc, out
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture(scope="module")
def browser():
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    opts = Options()
    opts.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1500,1250", "--hide-scrollbars",
                # nothing but 127.0.0.1 resolves: a request to the internet would fail
                "--host-resolver-rules=MAP * ~NOTFOUND , EXCLUDE 127.0.0.1"):
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    drv = webdriver.Chrome(service=Service(DRIVER), options=opts)
    try:
        yield drv
    finally:
        drv.quit()


def _wait(fn, timeout=30.0, step=0.02):
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout:
        v = fn()
        if v:
            return v, time.perf_counter() - t0
        time.sleep(step)
    raise AssertionError(f"timed out after {timeout} s")


def _shot(drv) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(drv.get_screenshot_as_png())).convert("RGB"))


def _run_number(drv) -> int:
    txt = drv.execute_script(MODEL, "status", "text") or ""
    return int(txt.split(":")[0].split()[1]) if txt.startswith("run ") else 0


def _non_blank(img: np.ndarray):
    flat = img.reshape(-1, 3)
    colours = len(np.unique(flat[:: max(1, len(flat) // 200_000)], axis=0))
    assert colours > 50, f"screenshot has only {colours} colours"
    assert img.std() > 10, "screenshot nearly uniform"


def test_page_moves_redraws_and_stays_local(server, browser, tmp_path):
    url, port, proc, _out = server
    drv = browser
    drv.get(url)
    _wait(lambda: _run_number(drv) >= 1, timeout=60)
    # every line drawn: the plots have their data
    time.sleep(0.5)
    before = _shot(drv)
    _non_blank(before)
    Image.fromarray(before).save(tmp_path / "before.png")
    n0 = _run_number(drv)
    v0 = drv.execute_script(MODEL, "offset", "value")
    table0 = drv.execute_script(MODEL, "metrics", "text")

    # drag the true-zone shift slider's handle to the right (a real pointer move)
    from selenium.webdriver import ActionChains

    handle = drv.execute_script(FIND, ".noUi-handle", "true-zone shift")
    assert handle is not None, "slider handle not found"
    ActionChains(drv).click_and_hold(handle).move_by_offset(60, 0).release().perform()
    t_release = time.perf_counter()
    _wait(lambda: _run_number(drv) > n0 and drv.execute_script(MODEL, "offset", "value") != v0)
    # the last run after the drag: wait until no run is pending (status stable for 0.5 s)
    last = _run_number(drv)
    while True:
        time.sleep(0.5)
        now = _run_number(drv)
        if now == last:
            break
        last = now
    redraw = time.perf_counter() - t_release
    v1 = drv.execute_script(MODEL, "offset", "value")
    assert v1 > v0
    # the metrics table follows: the true lower edge is the identified one plus the shift
    table1 = drv.execute_script(MODEL, "metrics", "text")
    assert table1 != table0
    from nnbc.model.plant import DZ_A

    assert f"{DZ_A + v1:.4g}" in table1 and f"{DZ_A:.4g}" in table0
    after = _shot(drv)
    _non_blank(after)
    Image.fromarray(after).save(tmp_path / "after.png")
    changed = np.any(np.abs(after.astype(int) - before.astype(int)) > 30, axis=2).mean()
    assert changed > 0.002, f"only {changed:.4%} of the pixels changed after the move"
    status = drv.execute_script(MODEL, "status", "text")
    print(f"\nexplore: offset {v0} -> {v1}; {status}; settled {redraw:.2f} s after the "
          f"release (includes the 0.5 s quiet check); {changed:.1%} pixels changed")
    if os.environ.get("NNBC_EXPLORE_SCREENSHOT"):
        Image.fromarray(after).save(os.environ["NNBC_EXPLORE_SCREENSHOT"])

    # a bad value: a visible message, the page still alive
    box = drv.execute_script(FIND, "input", "duration [s]")
    assert box is not None
    box.clear()
    box.send_keys("abc\n")
    msg, _ = _wait(lambda: drv.execute_script(MODEL, "message", "text"))
    assert "duration" in msg and "expected a number" in msg
    box.clear()
    box.send_keys("8\n")
    _wait(lambda: drv.execute_script(MODEL, "message", "text") == "")

    # the export button writes the scenario and the figures (worker thread)
    out_dir = Path(server[3])
    button = drv.execute_script(BUTTON, "export scenario")
    assert button is not None
    button.click()
    text, _ = _wait(lambda: "wrote" in (drv.execute_script(MODEL, "export_msg", "text") or "")
                    and drv.execute_script(MODEL, "export_msg", "text"), timeout=60)
    assert (out_dir / "scenario.toml").is_file() and (out_dir / "response.png").is_file()
    assert "offset = 0.08" in (out_dir / "scenario.toml").read_text()

    # no console error, no request beyond 127.0.0.1
    logs = drv.get_log("browser")
    errors = [e for e in logs if e["level"] == "SEVERE"]
    assert not errors, errors
    import json

    urls = []
    for entry in drv.get_log("performance"):
        m = json.loads(entry["message"])["message"]
        if m["method"] == "Network.requestWillBeSent":
            urls.append(m["params"]["request"]["url"])
        elif m["method"] == "Network.webSocketCreated":
            urls.append(m["params"]["url"])
    assert urls, "no network log"
    foreign = [u for u in urls if not u.startswith((f"http://127.0.0.1:{port}/",
                                                    f"ws://127.0.0.1:{port}/", "data:",
                                                    "blob:"))]
    assert not foreign, foreign
    assert any("/static/js/bokeh" in u for u in urls)
    assert proc.poll() is None, "server died"
