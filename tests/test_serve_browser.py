"""wmrtrack serve in a real browser: headless Debian Chromium driven by Playwright.

One server and one browser for the module.  The page's plotted data (what it drew on
its canvases, ``window.wmrtrack.drawn``) is compared with ``simulate()`` of the
values its controls hold."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from wmrtrack.cli import main
from wmrtrack.errors import ScenarioError
from wmrtrack.scenario.scenario import load_scenario, parse_scenario
from wmrtrack.serve.simulate import decimation
from wmrtrack.studies.single import simulate

CHROMIUM = "/usr/bin/chromium"
ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "scenarios" / "paper_nominal.toml"

pytestmark = pytest.mark.skipif(shutil.which(CHROMIUM) is None, reason="needs Debian's chromium")


@pytest.fixture(scope="module")
def server():
    import wmrtrack

    url = wmrtrack.serve(NOMINAL, laws="ailon+ismc,ailon+ctc")
    assert url.session.ready.wait(300), "kernels did not load"
    yield url
    url.stop()


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield b
        b.close()


@pytest.fixture
def page(browser, server):
    # bypass_csp: Playwright's wait_for_function evaluates strings, which the page's CSP forbids
    context = browser.new_context(bypass_csp=True, accept_downloads=True,
                                  viewport={"width": 1280, "height": 860})
    pg = context.new_page()
    pg.errors = []
    pg.on("console", lambda m: m.type == "error" and pg.errors.append(m.text))
    pg.on("pageerror", lambda e: pg.errors.append(str(e)))
    pg.goto(server)
    settle(pg)
    yield pg
    assert pg.errors == [], pg.errors
    context.close()


def settle(pg):
    """Wait until the page drew the answer to its latest request."""
    pg.wait_for_function("wmrtrack.drawCount > 0 && wmrtrack.drawnId === wmrtrack.seq", timeout=30000)


def drawn(pg) -> dict:
    """canvas id -> label -> (x, y) as the page drew them."""
    raw = pg.evaluate("""() => Object.fromEntries(Object.entries(wmrtrack.drawn).map(([k, ls]) =>
        [k, Object.fromEntries(ls.map(l => [l.label, [Array.from(l.x), Array.from(l.y)]]))]))""")
    return {k: {label: (np.array(x), np.array(y)) for label, (x, y) in v.items()} for k, v in raw.items()}


def scenario_of_page(pg):
    """The scenario of the values the page's controls hold, through the file route."""
    tables = pg.evaluate("wmrtrack.tables")
    data = load_scenario(NOMINAL).to_dict()
    data.update(tables)
    return parse_scenario(data)


def assert_plots_equal_simulate(plots, sc):
    r = simulate(sc)
    assert sc.simulation.record_every == 1  # trace row k is step k
    idx = decimation(sc.simulation.n_steps)
    idx = idx[idx < len(r.t)]  # a failed run stops at its failure
    f32 = {name: r[name][idx].astype(np.float32).astype(np.float64) for name in r.data}
    x, y = plots["plot-path"]["robot"]
    np.testing.assert_array_equal(x, f32["x"])
    np.testing.assert_array_equal(y, f32["y"])
    np.testing.assert_array_equal(plots["plot-path"]["reference"][1], f32["y_d"])
    for label, name in (("e1", "e1"), ("e2", "e2"), ("e3", "e3")):
        t, v = plots["plot-errors"][label]
        np.testing.assert_array_equal(t, f32["t"])
        np.testing.assert_array_equal(v, f32[name], err_msg=label)
    np.testing.assert_array_equal(plots["plot-velocity"]["ω_e"][1], f32["omega_e"])
    np.testing.assert_array_equal(plots["plot-torque"]["τ_R"][1], f32["tau_r"])
    return r


def test_page_draws_simulate_and_a_slider_move_redraws(page):
    first = drawn(page)
    assert_plots_equal_simulate(first, load_scenario(NOMINAL))
    page.focus("#steering\\.a")
    for _ in range(5):
        page.keyboard.press("ArrowRight")
    settle(page)
    a = float(page.input_value("#steering\\.a\\.box"))
    assert a == pytest.approx(2.0 + 5 * (10.0 - 0.1) / 500, abs=0.02)  # steps of the slider
    sc = scenario_of_page(page)
    assert sc.steering.a == a
    moved = drawn(page)
    assert np.abs(moved["plot-errors"]["e2"][1] - first["plot-errors"]["e2"][1]).max() > 1e-4
    assert_plots_equal_simulate(moved, sc)
    assert page.get_attribute("#status", "class") == "status ok"


def test_rapid_moves_end_on_the_latest(page):
    page.focus("#plant\\.mass_scale")
    for _ in range(12):  # no waiting: most answers are stale, aborted or superseded
        page.keyboard.press("ArrowLeft")
    settle(page)
    sc = scenario_of_page(page)
    assert sc.plant.mass_scale == pytest.approx(1.0 - 12 * 1.5 / 500, abs=0.004)
    assert_plots_equal_simulate(drawn(page), sc)


def test_law_and_reference_choice(page):
    page.select_option("#velocity-type", "ctc")
    settle(page)
    page.select_option("#reference", "line")
    settle(page)
    sc = scenario_of_page(page)
    assert sc.velocity.type == "ctc"
    data = sc.to_dict()
    data["reference"] = {"type": "line", "start": [0.0, 1.0], "heading": 0.2}
    r = assert_plots_equal_simulate(drawn(page), parse_scenario(data))
    assert r.ok and page.get_attribute("#status", "class") == "status ok"


def test_bad_value_shows_the_scenario_message(page):
    before = drawn(page)
    page.fill("#velocity\\.eps1\\.box", "-0.5")
    page.press("#velocity\\.eps1\\.box", "Enter")
    page.wait_for_function("wmrtrack.error !== ''")
    data = load_scenario(NOMINAL).to_dict()
    data["velocity"]["eps1"] = -0.5
    with pytest.raises(ScenarioError) as err:
        parse_scenario(data)
    assert page.inner_text("#status") == err.value.problems[0]
    assert page.errors == [("Failed to load resource: the server responded with a status of 400 "
                           "(Bad Request)")]
    page.errors.clear()
    assert page.get_attribute("#status", "class") == "status error"
    assert drawn(page)["plot-errors"]["e1"][1].tolist() == before["plot-errors"]["e1"][1].tolist()
    page.fill("#velocity\\.eps1\\.box", "0.02")  # a good value clears it
    page.press("#velocity\\.eps1\\.box", "Enter")
    settle(page)
    assert page.get_attribute("#status", "class") == "status ok"
    assert_plots_equal_simulate(drawn(page), scenario_of_page(page))


def test_download_is_checked_and_reruns_the_numbers_shown(page, tmp_path):
    page.fill("#initial\\.theta\\.box", "0.25")
    page.press("#initial\\.theta\\.box", "Enter")
    settle(page)
    with page.expect_download() as info:
        page.click("#download")
    path = tmp_path / "scenario.toml"
    info.value.save_as(path)
    assert info.value.suggested_filename == "scenario.toml"
    assert main(["check", str(path)]) == 0
    sc = load_scenario(path)
    assert sc.initial.theta == 0.25
    shown = page.evaluate("wmrtrack.run.header")
    r = simulate(sc)
    assert r.final == shown["final"]
    assert json.loads(json.dumps(r.metrics))["rms_pos_after"] == shown["metrics"]["rms_pos_after"]


def test_band_toggle(page, server):
    from wmrtrack.studies.montecarlo import monte_carlo

    page.check("#band")
    page.wait_for_function("wmrtrack.band !== null && wmrtrack.band.id === wmrtrack.seq", timeout=60000)
    page.wait_for_function("wmrtrack.drawn['plot-pos'].length === 2")
    sc = scenario_of_page(page)
    mc = monte_carlo(sc.replace(extras={"montecarlo": server.session.band_table(sc)}))
    p50 = np.nanpercentile(mc.band[mc.ok][:, :, 0], 50, axis=0).astype(np.float32)
    t, y = drawn(page)["plot-pos"]["band p50"]
    np.testing.assert_array_equal(t, mc.t_band.astype(np.float32))
    np.testing.assert_allclose(y, p50, rtol=1e-6)
    assert "band: 100/100 ok" in page.inner_text("#status")


def test_two_tabs_never_mix(browser, server, page):
    other = page.context.new_page()
    other.goto(server)
    settle(other)
    page.focus("#steering\\.b")
    other.focus("#steering\\.gamma")
    for _ in range(4):  # interleaved moves in both tabs
        page.keyboard.press("ArrowRight")
        other.keyboard.press("ArrowLeft")
    settle(page)
    settle(other)
    mine, theirs = scenario_of_page(page), scenario_of_page(other)
    assert mine.steering.b > 6.0 and mine.steering.gamma == 1.0
    assert theirs.steering.gamma < 1.0 and theirs.steering.b == 6.0
    assert_plots_equal_simulate(drawn(page), mine)
    assert_plots_equal_simulate(drawn(other), theirs)
    assert page.evaluate("wmrtrack.tab") != other.evaluate("wmrtrack.tab")


def test_kernel_progress_then_first_draw(browser):
    """Until the served scenario's kernel is loaded the page says so; it draws once it is."""
    import threading
    import time

    from wmrtrack.serve.api import start

    server, sock, url, session = start(NOMINAL, laws="ailon+ismc,ailon+ctc")
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    try:
        while not server.started:
            time.sleep(0.01)
        context = browser.new_context(bypass_csp=True)
        pg = context.new_page()
        pg.goto(url)
        pg.wait_for_function("document.getElementById('kernels').textContent !== ''")
        assert pg.inner_text("#kernels") == "kernels 0/2 ready…"
        assert pg.inner_text("#status") == "loading kernels…"
        assert pg.evaluate("wmrtrack.seq") == 0  # nothing sent before a kernel is there
        threading.Thread(target=session.warm, daemon=True).start()
        settle(pg)
        pg.wait_for_function("document.getElementById('kernels').textContent === ''")
        assert_plots_equal_simulate(drawn(pg), load_scenario(NOMINAL))
        context.close()
    finally:
        server.should_exit = True
        thread.join(5)
