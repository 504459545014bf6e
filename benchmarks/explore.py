"""Redraw time of the ``nnbc explore`` page for an 8 s run (80 000 samples).

    PYTHONPATH=src python benchmarks/explore.py [--repeats N] [--no-browser]
                                                [--out benchmarks/explore.json]

1. Server side, for the compensator sets ``nn-tracking-sigma`` alone and
   ``constant-bias + nn-tracking-sigma`` (the page's default): a slider change ->
   scenario built and checked, compensators simulated, plot data decimated and handed to
   the Bokeh document (``Page`` with the computation in the callback).  Reported: the
   computation (``compute``) and the whole callback, medians and maxima over the repeats.
2. End to end, in headless Chromium (if ``chromium``, ``chromedriver`` and selenium are
   installed): the server started as ``nnbc explore --no-browser`` on 127.0.0.1 (the
   default page: constant-bias and nn-tracking-sigma).  First view: the page opened in a
   new tab (browser cache off) on the warm server, to the frame after the first run's
   status shows (the plots drawn).  Redraw: the true-zone shift slider's handle gets an
   arrow key (one step) and the clock runs until the page's status line shows the new run
   (the status arrives in the same document patch as the plot data).  Two clocks:
   Selenium's (key sent ->
   status seen, polling every 10 ms, includes WebDriver's own latency) and the page's
   (``performance.now()`` at the keydown -> the first animation frame after the status
   changed, i.e. the frame showing the new plots; and -> the frame after the metrics
   table changed, which the server sends in a second patch right after the plots).

Prints a table and writes JSON.  Numbers depend on the machine's load (reported).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
sys.path.insert(0, str(SRC))


def server_side(comps, repeats: int) -> dict:
    from bokeh.document import Document

    from nnbc.explore.app import Page
    from nnbc.explore.session import Settings

    page = Page(Document(), Settings(compensators={c: {} for c in comps}), threaded=False)
    comp_t, total_t = [], []
    for i in range(repeats):
        page.w["offset"].value = 0.001 * (i + 1)
        assert page.message.text == "", page.message.text
        comp_t.append(page.outcome.elapsed)
        total_t.append(page.last_redraw)
    n = len(page.outcome.runs[comps[-1]].result.t)
    return {"compensators": list(comps), "samples": n,
            "compute_s": {"median": statistics.median(comp_t), "max": max(comp_t)},
            "callback_s": {"median": statistics.median(total_t), "max": max(total_t)}}


#: JS, in the page: the time of the next keydown on the handle, and of the first animation
#: frame after the status line changed (the frame that shows the new run).
ARM = """
const handle = arguments[0];
const st = Bokeh.documents[0].get_model_by_name('status');
const old = st.text;
const tab = Bokeh.documents[0].get_model_by_name('metrics');
const old_tab = tab.text;
window.__t_key = null; window.__t_draw = null; window.__t_table = null;
(function poll_tab() {
  if (tab.text !== old_tab) requestAnimationFrame(() => { window.__t_table = performance.now(); });
  else requestAnimationFrame(poll_tab);
})();
handle.addEventListener('keydown', () => { window.__t_key = performance.now(); }, {once: true});
(function poll() {
  if (st.text !== old) requestAnimationFrame(() => { window.__t_draw = performance.now(); });
  else requestAnimationFrame(poll);
})();
"""


#: JS (async): resolves after two animation frames (the frame after the one that drew).
FRAMES = "const done = arguments[arguments.length - 1]; " \
         "requestAnimationFrame(() => requestAnimationFrame(() => done(performance.now())));"


def first_view(drv, url, run_no, repeats: int) -> dict:
    """Open the page ``repeats`` times on the (warm) server, each a new Bokeh session in
    a fresh tab with the browser cache disabled: the clock runs from the navigation start
    to the second animation frame after the status line shows run 1 (the plots of the
    first run drawn)."""
    drv.execute_cdp_cmd("Network.enable", {})
    drv.execute_cdp_cmd("Network.setCacheDisabled", {"cacheDisabled": True})
    times, in_page = [], []
    for _ in range(repeats):
        drv.switch_to.new_window("tab")
        drv.execute_cdp_cmd("Network.enable", {})
        drv.execute_cdp_cmd("Network.setCacheDisabled", {"cacheDisabled": True})
        t0 = time.perf_counter()
        drv.get(url)
        while run_no() < 1:
            if time.perf_counter() - t0 > 60:
                raise RuntimeError("no first view within 60 s")
            time.sleep(0.01)
        t_frame = drv.execute_async_script(FRAMES)
        times.append(time.perf_counter() - t0)
        in_page.append(t_frame / 1e3)  # performance.now() counts from navigation start
        print(f"first view {len(times)}: {times[-1]:.2f} s", file=sys.stderr, flush=True)
        old = drv.current_window_handle
        drv.close()
        drv.switch_to.window([h for h in drv.window_handles if h != old][0])
    return {"open_to_drawn_s": {"median": statistics.median(times), "max": max(times),
                                "all": times},
            "navigation_to_drawn_frame_s": {"median": statistics.median(in_page),
                                            "max": max(in_page), "all": in_page}}


def browser_side(repeats: int) -> dict | None:
    chromium, driver = shutil.which("chromium"), shutil.which("chromedriver")
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.options import Options
        from selenium.webdriver.chrome.service import Service
        from selenium.webdriver.common.keys import Keys
    except ImportError:
        return None
    if not (chromium and driver):
        return None
    sys.path.insert(0, str(SRC.parent / "tests" / "explore"))
    from test_explore_browser import FIND, MODEL

    tmp = Path(tempfile.mkdtemp())
    log = open(tmp / "server.log", "wb")  # a file: an unread pipe could stall the server
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-m", "nnbc", "explore", "--port",
                             str(port), "--no-browser", "--out", str(tmp / "out")],
                            env={**os.environ, "PYTHONPATH": str(SRC)},
                            stdout=subprocess.DEVNULL, stderr=log)
    opts = Options()
    opts.binary_location = chromium
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1500,1250",
                "--host-resolver-rules=MAP * ~NOTFOUND , EXCLUDE 127.0.0.1"):
        opts.add_argument(arg)
    drv = None
    try:
        url = f"http://127.0.0.1:{port}/"
        t_start = time.monotonic()  # a cold start compiles the kernels: minutes at load
        while True:
            try:
                urllib.request.urlopen(url, timeout=2).close()
                break
            except OSError:
                if proc.poll() is not None:
                    raise RuntimeError("nnbc explore exited: " + (tmp / "server.log")
                                       .read_text(errors="replace")) from None
                if time.monotonic() - t_start > 600:
                    raise RuntimeError("nnbc explore did not answer within 600 s") from None
                time.sleep(0.3)
        server_start = time.monotonic() - t_start
        drv = webdriver.Chrome(service=Service(driver), options=opts)
        drv.set_script_timeout(30)

        def run_no():
            txt = drv.execute_script(MODEL, "status", "text") or ""
            return int(txt.split(":")[0].split()[1]) if txt.startswith("run ") else 0

        # warm the server (its first session), then time the first views
        drv.get(url)
        t0 = time.monotonic()
        while run_no() < 1 and time.monotonic() - t0 < 60:
            time.sleep(0.05)
        first = first_view(drv, url, run_no, max(3, repeats // 3))
        drv.get(url)
        t0 = time.monotonic()
        while run_no() < 1 and time.monotonic() - t0 < 60:
            time.sleep(0.05)
        handle = drv.execute_script(FIND, ".noUi-handle", "true-zone shift")
        handle.click()
        time.sleep(1.0)
        times, js_times, tab_times = [], [], []
        for _ in range(repeats):
            n0 = run_no()
            drv.execute_script(ARM, handle)
            t0 = time.perf_counter()
            handle.send_keys(Keys.ARROW_RIGHT)
            while run_no() <= n0:
                if time.perf_counter() - t0 > 30:
                    raise RuntimeError("no redraw within 30 s")
                time.sleep(0.01)
            times.append(time.perf_counter() - t0)
            for _ in range(100):
                dt = drv.execute_script("return window.__t_draw && window.__t_key ? "
                                        "window.__t_draw - window.__t_key : null;")
                if dt is not None:
                    js_times.append(dt / 1e3)
                    break
                time.sleep(0.01)
            for _ in range(100):
                dt = drv.execute_script("return window.__t_table && window.__t_key ? "
                                        "window.__t_table - window.__t_key : null;")
                if dt is not None:
                    tab_times.append(dt / 1e3)
                    break
                time.sleep(0.01)
            time.sleep(0.3)
        status = drv.execute_script(MODEL, "status", "text")
        return {"compensators": ["constant-bias", "nn-tracking-sigma"], "first_view": first,
                "server_start_s": server_start,
                "key_to_status_s":
                {"median": statistics.median(times), "max": max(times), "all": times},
                "keydown_to_next_frame_s": {"median": statistics.median(js_times),
                                            "max": max(js_times), "all": js_times},
                "keydown_to_table_frame_s": {"median": statistics.median(tab_times),
                                             "max": max(tab_times), "all": tab_times},
                "last_status": status}
    finally:
        if drv is not None:
            drv.quit()
        proc.terminate()
        proc.wait(timeout=10)
        log.close()
        text = (tmp / "server.log").read_text(errors="replace")
        if "Traceback" in text:
            print("server log has a traceback:\n" + text, file=sys.stderr)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--no-browser", action="store_true")
    ap.add_argument("--out", default=str(Path(__file__).parent / "explore.json"))
    args = ap.parse_args(argv)
    load0 = list(os.getloadavg())
    res = {"server": [server_side(c, args.repeats) for c in
                      (("nn-tracking-sigma",), ("constant-bias", "nn-tracking-sigma"))]}
    res["browser"] = None if args.no_browser else browser_side(args.repeats)
    import numba
    import numpy

    res["machine"] = {"python": platform.python_version(), "numpy": numpy.__version__,
                      "numba": numba.__version__, "cpus": os.cpu_count(),
                      "load_average_start": load0,
                      "load_average": list(os.getloadavg())}
    print(f"{'8 s run, slider change':44s} {'median':>9s} {'max':>9s}")
    for r in res["server"]:
        lab = " + ".join(r["compensators"])
        print(f"{'compute: ' + lab:44s} {r['compute_s']['median'] * 1e3:7.1f}ms "
              f"{r['compute_s']['max'] * 1e3:7.1f}ms")
        print(f"{'callback (compute + plot data): ' + lab:44s} "
              f"{r['callback_s']['median'] * 1e3:7.1f}ms {r['callback_s']['max'] * 1e3:7.1f}ms")
    if res["browser"]:
        b = res["browser"]["first_view"]["open_to_drawn_s"]
        print(f"{'browser: first view, open -> plots drawn':44s} {b['median'] * 1e3:7.1f}ms "
              f"{b['max'] * 1e3:7.1f}ms")
        b = res["browser"]["key_to_status_s"]
        print(f"{'browser: key -> status seen (selenium poll)':44s} {b['median'] * 1e3:7.1f}ms "
              f"{b['max'] * 1e3:7.1f}ms")
        b = res["browser"]["keydown_to_next_frame_s"]
        print(f"{'browser: keydown -> plots frame (in page)':44s} {b['median'] * 1e3:7.1f}ms "
              f"{b['max'] * 1e3:7.1f}ms")
        b = res["browser"]["keydown_to_table_frame_s"]
        print(f"{'browser: keydown -> table frame (in page)':44s} {b['median'] * 1e3:7.1f}ms "
              f"{b['max'] * 1e3:7.1f}ms")
    else:
        print("browser part skipped (needs chromium, chromedriver, selenium: "
              ".ci/install-system browser; pip install selenium)")
    print(f"load average {res['machine']['load_average']}")
    Path(args.out).write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
