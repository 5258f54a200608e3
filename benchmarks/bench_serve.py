"""Latency of ``wmrtrack serve``: from a slider move to the redrawn plot, in a real browser.

The page is the real one (``wmrtrack serve`` of the paper's nominal case, 30 s at
dt = 1 ms, Eq 7 + ISMC, kernels warm, no Monte Carlo band, in its own process as a
user starts it), in headless Debian Chromium driven by Playwright.  Each move is one ArrowRight / ArrowLeft key press on
the focused slider of the steering gain ``a`` (alternating, so the case stays near
the paper's); the script waits until the page has drawn the answer to that move
before the next one.  Per move:

* ``page``: from the slider's input event (its ``timeStamp``) to the animation frame
  after the five plots were redrawn, measured in the page (``performance.now()``);
  split into ``request`` (input to request sent), ``server`` (request sent to
  answer read: HTTP, validation, the run, transfer; of which ``compute``, the
  server's own time for the batch, the engine and the payload), ``draw``
  (decoding and drawing) and ``frame`` (to the next animation frame);
* ``harness``: wall time in this script from before the key press to Playwright
  seeing the new drawing (adds Playwright's round trips to the browser).

Peer, side by side in the same browser: a null page, a slider whose input event
fetches a 40-byte JSON from a plain ``http.server`` on 127.0.0.1 (its own process)
and draws one line
on a canvas; the same ``page`` and ``harness`` figures.  Its ``page`` figure is the
floor of the browser, the loopback HTTP round trip and one frame; the ratio says how
much the app adds.  Rounds interleave the two pages.

Run::

    python benchmarks/bench_serve.py [--moves 40] [--rounds 3] [--json PATH] [--results [PATH]]

``--results`` writes benchmarks/results/bench_serve.json (benchmarks/README.md):
``page_ms`` and ``page_p90_ms`` (the app's slider move to redrawn plot),
``null_page_ms``, ``harness_ms``, ``app_over_null_page``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

from _results import Results, add_results_argument

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"

NULL_PAGE = """<!doctype html><meta charset="utf-8"><input id="s" type="range" min="0" max="100"
value="50"><canvas id="c" width="600" height="200"></canvas><script>
window.bench = {latency: [], count: 0, seq: 0};
document.getElementById("s").addEventListener("input", async (ev) => {
  const id = ++bench.seq, t0 = ev.timeStamp;
  const r = await (await fetch("URL?v=" + ev.target.value)).json();
  if (id !== bench.seq) return;
  const g = document.getElementById("c").getContext("2d");
  g.clearRect(0, 0, 600, 200); g.beginPath(); g.moveTo(0, 100); g.lineTo(600, 2 * r.v); g.stroke();
  requestAnimationFrame(() => { bench.latency.push(performance.now() - t0); bench.count++; });
});
</script>"""


NULL_SERVER = r"""
import http.server, json, sys

class Null(http.server.BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"  # keep-alive, as uvicorn

    def do_GET(self):
        v = self.path.partition("v=")[2] or "0"
        body = json.dumps({"v": float(v), "ok": True}).encode()
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        self.send_header("Access-Control-Allow-Origin", "*")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args):
        pass

server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Null)
print(server.server_address[1], flush=True)
server.serve_forever()
"""
"""The null page's server: a plain http.server in its own process, as the app's is."""


def _median(xs):
    return statistics.median(xs) if xs else float("nan")


def _p90(xs):
    return sorted(xs)[int(0.9 * (len(xs) - 1))] if xs else float("nan")


def app_moves(page, moves: int, start: int) -> dict:
    """``moves`` key presses on the app's slider; per-move figures [ms]."""
    harness = []
    page.bring_to_front()  # a background tab gets an animation frame a second
    page.focus("#steering\\.a")
    for k in range(moves):
        n = page.evaluate("wmrtrack.drawCount")
        t0 = time.perf_counter()
        page.keyboard.press("ArrowRight" if (start + k) % 2 == 0 else "ArrowLeft")
        page.wait_for_function(f"wmrtrack.drawCount > {n} && wmrtrack.drawnId === wmrtrack.seq "
                               f"&& wmrtrack.timings.length > 0", polling="raf")
        harness.append(1e3 * (time.perf_counter() - t0))
    timings = page.evaluate(f"wmrtrack.timings.slice(-{moves})")
    return {
        "page": [t["frame"] - t["input"] for t in timings],
        "request": [t["sent"] - t["input"] for t in timings],
        "server": [t["received"] - t["sent"] for t in timings],
        "compute": [t["compute"] for t in timings],
        "draw": [t["drawn"] - t["received"] for t in timings],
        "frame": [t["frame"] - t["drawn"] for t in timings],
        "harness": harness,
    }


def null_moves(page, moves: int, start: int) -> dict:
    harness = []
    page.bring_to_front()
    page.focus("#s")
    before = page.evaluate("bench.latency.length")
    for k in range(moves):
        n = page.evaluate("bench.count")
        t0 = time.perf_counter()
        page.keyboard.press("ArrowRight" if (start + k) % 2 == 0 else "ArrowLeft")
        page.wait_for_function(f"bench.count > {n}", polling="raf")
        harness.append(1e3 * (time.perf_counter() - t0))
    return {"page": page.evaluate(f"bench.latency.slice({before})"), "harness": harness}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--moves", type=int, default=40, help="slider moves per round and page")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None)
    add_results_argument(ap, "bench_serve")
    args = ap.parse_args()
    rec = Results("bench_serve")

    import httpx
    from playwright.sync_api import sync_playwright

    from wmrtrack.scenario.scenario import load_scenario
    from wmrtrack.studies.single import simulate

    scenario = ROOT / "scenarios" / "paper_nominal.toml"
    server = subprocess.Popen([sys.executable, "-m", "wmrtrack.cli", "serve", str(scenario),
                               "--no-browser", "--laws", "ailon+ismc"],
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    url = server.stdout.readline().split()[2]
    while not httpx.get(url + "api/progress", timeout=30).json()["ready"]:
        time.sleep(0.2)
    null = subprocess.Popen([sys.executable, "-c", NULL_SERVER], stdout=subprocess.PIPE, text=True)
    null_url = f"http://127.0.0.1:{null.stdout.readline().strip()}/v"

    sc = load_scenario(scenario)  # the compute floor, in this process
    sim = []
    for _ in range(3):
        simulate(sc)
    for _ in range(30):
        t0 = time.perf_counter()
        simulate(sc)
        sim.append(1e3 * (time.perf_counter() - t0))

    app = {k: [] for k in ("page", "request", "server", "compute", "draw", "frame", "harness")}
    peer = {"page": [], "harness": []}
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        ctx = browser.new_context(bypass_csp=True, viewport={"width": 1280, "height": 860})
        page = ctx.new_page()
        page.goto(url)
        page.wait_for_function("wmrtrack.drawCount > 0", timeout=120000)
        other = ctx.new_page()
        other.set_content(NULL_PAGE.replace("URL", null_url))
        app_moves(page, 5, 0)  # warm-up: JIT of the page's code, connections
        null_moves(other, 5, 0)
        for r in range(args.rounds):
            got = app_moves(page, args.moves, r)
            for k in app:
                app[k] += got[k]
            got = null_moves(other, args.moves, r)
            for k in peer:
                peer[k] += got[k]
        browser.close()
    server.send_signal(signal.SIGINT)
    server.wait(30)
    null.terminate()
    null.wait(30)

    rows = [("app: slider move -> redrawn plot (page)", app["page"]),
            ("  input -> request sent", app["request"]),
            ("  request -> answer read (HTTP + simulate + payload)", app["server"]),
            ("    of which the server's run (batch, engine, payload)", app["compute"]),
            ("  decode + draw five plots", app["draw"]),
            ("  draw -> next animation frame", app["frame"]),
            ("app: key press -> drawing seen (harness)", app["harness"]),
            ("null page: slider move -> redrawn (page)", peer["page"]),
            ("null page: key press -> drawing seen (harness)", peer["harness"]),
            ("simulate() alone, in this process", sim)]
    print(f"wmrtrack serve latency, {len(app['page'])} moves per page "
          f"({args.rounds} rounds x {args.moves}); {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}")
    print(f"{'':58s} {'median ms':>10s} {'p90 ms':>8s}")
    for label, xs in rows:
        print(f"{label:58s} {_median(xs):10.1f} {_p90(xs):8.1f}")
    ratio = _median(app["page"]) / _median(peer["page"])
    print(f"app / null page (page medians): {ratio:.2f}x; goal: app page median <= 100 ms")
    if args.json:
        out = {label.strip(): {"median_ms": _median(xs), "p90_ms": _p90(xs), "n": len(xs)}
               for label, xs in rows}
        out["ratio_app_to_null_page"] = ratio
        out["load"] = os.getloadavg()[0]
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    if args.results:
        rec.figure("page_ms", _median(app["page"]), "ms", note=f"median of {len(app['page'])} moves")
        rec.figure("page_p90_ms", _p90(app["page"]), "ms")
        rec.figure("harness_ms", _median(app["harness"]), "ms")
        rec.figure("null_page_ms", _median(peer["page"]), "ms")
        rec.figure("app_over_null_page", ratio, "x")
        print(f"wrote {rec.write(args.results)}")


if __name__ == "__main__":
    main()
