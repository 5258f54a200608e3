"""wmrtrack serve at the server level: the gate (Host, token, Origin, size), requests
validated as scenario files, payloads equal to simulate(), latest request wins, the
TOML download, the command line and wmrtrack.serve in every import order."""

from __future__ import annotations

import asyncio
import json
import signal
import subprocess
import sys
import warnings
from pathlib import Path

import httpx
import numpy as np
import pytest

with warnings.catch_warnings():  # starlette asks for httpx2, which is not installed
    warnings.simplefilter("ignore")
    from starlette.testclient import TestClient

from wmrtrack.cli import main
from wmrtrack.errors import ScenarioError
from wmrtrack.scenario.scenario import load_scenario, parse_scenario
from wmrtrack.serve.app import make_app
from wmrtrack.serve.security import host_name
from wmrtrack.serve.simulate import (
    MAX_BODY,
    MAX_STEPS,
    SERIES,
    Session,
    decimation,
    decode,
)
from wmrtrack.studies.single import simulate

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "scenarios" / "paper_nominal.toml"
LAWS = [("ailon", "ismc"), ("ailon", "ctc")]  # the paper's kernels, shared with other tests
TOKEN = "tok-" + "x" * 20
ORIGIN = "http://127.0.0.1:8000"


@pytest.fixture(scope="module")
def session():
    s = Session(load_scenario(NOMINAL), LAWS)
    s.warm()
    return s


@pytest.fixture
def client(session):
    with TestClient(make_app(session, TOKEN), base_url=ORIGIN) as c:
        yield c


def post(client, path, body, **headers):
    return client.post(f"/{TOKEN}/{path}", content=json.dumps(body),
                       headers={"Origin": ORIGIN, "Content-Type": "application/json", **headers})


def request_of(session, rid=1, tab="t", **changes):
    """A request body: the served tables with ``changes`` as {"steering.a": 3.0}."""
    tables = json.loads(json.dumps(session.state()["tables"]))
    for path, value in changes.items():
        table, key = path.split(".")
        tables[table][key] = value
    return {"id": rid, "tab": tab, "reference": "scenario", "tables": tables}


def scenario_with(base, **changes):
    """``base`` with ``changes`` made through the scenario-file route."""
    data = base.to_dict()
    for path, value in changes.items():
        table, key = path.split(".")
        data[table][key] = value
    return parse_scenario(data)


def expected(sc) -> dict:
    r = simulate(sc)
    assert sc.simulation.record_every == 1  # trace row k is step k
    idx = decimation(sc.simulation.n_steps)
    idx = idx[idx < len(r.t)]  # a failed run stops at its failure
    return {name: r[name][idx].astype(np.float32) for name in SERIES}, r


def series_of(payload) -> tuple[dict, dict]:
    header, data = decode(payload)
    n = header["n"]
    assert data.size == n * len(header["series"])
    return header, {name: data[k * n:(k + 1) * n] for k, name in enumerate(header["series"])}


# -- the gate -------------------------------------------------------------------------

def test_page_and_assets_need_the_token(client):
    page = client.get(f"/{TOKEN}/")
    assert page.status_code == 200 and "app.js" in page.text
    assert "default-src 'self'" in page.headers["content-security-policy"]
    assert client.get(f"/{TOKEN}/app.js").headers["content-type"].startswith("text/javascript")
    for path in ("/", "/app.js", f"/{TOKEN[:-1]}/", f"/{TOKEN}x/", f"/x{TOKEN}/", f"/{TOKEN}"):
        r = client.get(path)
        assert r.status_code == 403 and "token" in r.text, path


def test_no_file_beyond_the_page(client):
    for path in ("../pyproject.toml", "static/app.js", "api/../../etc/passwd", "__init__.py",
                 "%2e%2e/%2e%2e/README.md"):
        assert client.get(f"/{TOKEN}/{path}").status_code in (403, 404), path


@pytest.mark.parametrize("host", ["evil.example", "127.0.0.1.evil.example", "10.0.0.1:8000", ""])
def test_non_loopback_host_refused(client, host):
    r = client.get(f"/{TOKEN}/api/state", headers={"Host": host})
    assert r.status_code == 403 and "loopback" in r.text


def test_binds_loopback_only():
    from wmrtrack.serve.api import bind

    sock = bind(0)
    try:
        assert sock.getsockname()[0] == "127.0.0.1"
    finally:
        sock.close()


def test_loopback_names():
    assert [host_name(h) for h in ("127.0.0.1:80", "LOCALHOST", "[::1]:9", "localhost:1")] == \
           ["127.0.0.1", "localhost", "::1", "localhost"]
    assert host_name("evil.example:80") == "evil.example"


@pytest.mark.parametrize("headers, word", [
    ({"Origin": "http://evil.example"}, "origin"),
    ({"Origin": "http://127.0.0.1:9999"}, "origin"),
    ({"Origin": None}, "without Origin"),
    ({"Sec-Fetch-Site": "cross-site"}, "cross-site"),
])
def test_foreign_requests_refused(client, session, headers, word):
    h = {"Origin": ORIGIN, **headers}
    h = {k: v for k, v in h.items() if v is not None}
    r = client.post(f"/{TOKEN}/api/run", content=json.dumps(request_of(session)), headers=h)
    assert r.status_code == 403 and word in r.text


def test_cross_site_get_refused(client):
    r = client.get(f"/{TOKEN}/api/state", headers={"Sec-Fetch-Site": "cross-site"})
    assert r.status_code == 403


def test_body_size_capped(client, session):
    big = request_of(session)
    big["pad"] = "x" * MAX_BODY
    assert post(client, "api/run", big).status_code == 413

    def chunks():  # no Content-Length: capped as it arrives
        yield b'{"pad": "'
        for _ in range(MAX_BODY // 1024 + 2):
            yield b"x" * 1024
        yield b'"}'

    r = client.post(f"/{TOKEN}/api/run", content=chunks(), headers={"Origin": ORIGIN})
    assert r.status_code == 413


def test_step_cap_at_start():
    sc = load_scenario(NOMINAL)
    long = sc.replace(simulation=sc.simulation.model_copy(update={"t_final": 1.001 * MAX_STEPS * 1e-3}))
    with pytest.raises(ScenarioError, match="at most"):
        Session(long, LAWS)


# -- runs -----------------------------------------------------------------------------

def test_run_equals_simulate_of_the_request(client, session):
    want, _ = expected(scenario_with(session.base, **{"steering.a": 3.0, "plant.mass_scale": 1.2}))
    r = post(client, "api/run", request_of(session, 5, "A", **{"steering.a": 3.0,
                                                             "plant.mass_scale": 1.2}))
    assert r.status_code == 200
    assert r.headers["x-run-id"] == "5" and r.headers["x-tab"] == "A"
    header, got = series_of(r.content)
    assert header["status"] == "ok" and 1000 <= header["n"] <= 2000
    for name in SERIES:
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)
    base, _ = expected(session.base)
    assert np.abs(got["e2"] - base["e2"]).max() > 1e-3  # the request's values were run


def test_reference_choice_and_law_change(client, session):
    ctc = json.loads(json.dumps(session.state()["laws"]["velocity"]["ctc"]["values"]))
    body = request_of(session)
    body["tables"]["velocity"] = ctc
    body["reference"] = "sine"
    r = post(client, "api/run", body)
    assert r.status_code == 200
    data = session.base.to_dict()
    data["velocity"] = ctc
    data["reference"] = {"type": "graph", "g": "1 + 2*sin(0.4*x)"}
    want, run = expected(parse_scenario(data))
    assert run.ok
    _, got = series_of(r.content)
    np.testing.assert_array_equal(got["tau_l"], want["tau_l"])
    np.testing.assert_array_equal(got["y_d"], want["y_d"])


def test_failed_run_is_a_status(client, session):
    r = post(client, "api/run", request_of(session, **{"velocity.k1": 1e-6, "velocity.k2": 1e-6,
                                                       "plant.mass_scale": 0.5, "initial.theta": 1.4}))
    assert r.status_code == 200
    header, _ = series_of(r.content)
    want = simulate(scenario_with(session.base, **{"velocity.k1": 1e-6, "velocity.k2": 1e-6,
                                                   "plant.mass_scale": 0.5, "initial.theta": 1.4}))
    assert (header["status"], header["message"]) == (want.status, want.message)


@pytest.mark.parametrize("changes", [
    {"steering.a": -1.0},
    {"steering.a": "two"},
    {"velocity.eps1": 0.0},
    {"plant.mass_scale": True},
    {"initial.z": 1.0},
    {"velocity.type": "smc"},
])
def test_bad_value_gets_the_scenario_file_message(client, session, changes):
    with pytest.raises(ScenarioError) as err:
        scenario_with(session.base, **changes)
    r = post(client, "api/run", request_of(session, 3, "B", **changes))
    assert r.status_code == 400
    assert r.json() == {"error": err.value.problems[0], "id": 3, "tab": "B"}


def test_nan_gets_the_scenario_file_message(client, session):
    text = json.dumps(request_of(session)).replace('"a": 2.0', '"a": NaN', 1)
    assert "NaN" in text
    r = client.post(f"/{TOKEN}/api/run", content=text, headers={"Origin": ORIGIN})
    assert r.status_code == 400
    assert r.json()["error"] == "[steering] a = nan: must be a finite number (not nan or inf)"


@pytest.mark.parametrize("mutate, words", [
    (lambda b: b["tables"].update(simulation={"t_final": 1e6}), "[simulation] cannot be changed"),
    (lambda b: b["tables"].update(robot={"mass": 1.0}), "[robot] cannot be changed"),
    (lambda b: b.update(reference="/etc/passwd"), "not offered"),
    (lambda b: b["tables"].update(velocity={"type": "pi"}), "not offered by this server"),
    (lambda b: b.update(id="7"), "id = '7'"),
    (lambda b: b.update(tables=[1]), "tables: must be an object"),
])
def test_requests_outside_the_page_refused(client, session, mutate, words):
    body = request_of(session)
    mutate(body)
    r = post(client, "api/run", body)
    assert r.status_code == 400 and words in r.json()["error"]


def test_latest_request_wins_and_tabs_keep_their_own(session):
    app = make_app(session, TOKEN)

    async def go():
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url=ORIGIN) as c:
            async def send(rid, tab, a):
                body = json.dumps(request_of(session, rid, tab, **{"steering.a": a}))
                return await c.post(f"/{TOKEN}/api/run", content=body, headers={"Origin": ORIGIN})

            return await asyncio.gather(send(1, "A", 2.5), send(2, "A", 3.0), send(3, "A", 3.5),
                                        send(1, "B", 1.5))

    a1, a2, a3, b1 = asyncio.run(go())
    assert a2.status_code == 204 and a2.headers["x-superseded"] == "1" and not a2.content
    assert a3.status_code == 200 and b1.status_code == 200
    assert a1.status_code in (200, 204)
    for res, tab, a in ((a3, "A", 3.5), (b1, "B", 1.5)):
        assert res.headers["x-tab"] == tab
        _, got = series_of(res.content)
        want, _ = expected(scenario_with(session.base, **{"steering.a": a}))
        np.testing.assert_array_equal(got["e1"], want["e1"])


def test_band_percentiles(client, session):
    from wmrtrack.studies.montecarlo import monte_carlo

    r = post(client, "api/band", request_of(session))
    assert r.status_code == 200
    header, data = decode(r.content)
    n = header["n"]
    assert header["samples"] == 100 and header["ok"] == 100
    sc = session.base.replace(extras={"montecarlo": session.band_table(session.base)})
    mc = monte_carlo(sc)
    want = np.nanpercentile(mc.band[mc.ok], [5, 50, 95], axis=0)
    np.testing.assert_array_equal(data[:n], mc.t_band.astype(np.float32))
    np.testing.assert_allclose(data[n:].reshape(3, 3, n), want.transpose(2, 0, 1), rtol=1e-6)


def test_band_spread_follows_the_page_or_the_file(session):
    table = session.band_table(scenario_with(session.base, **{"plant.mass_scale": 1.5}))
    assert table["vary"]["plant.mass_scale"]["uniform"] == pytest.approx([1.35, 1.65])
    mc = load_scenario(ROOT / "scenarios" / "montecarlo.toml")
    assert Session(mc, LAWS).band_table(mc)["vary"] == mc.extras["montecarlo"]["vary"]


def test_toml_download_checks_and_reruns(client, session, tmp_path, capsys):
    changes = {"steering.b": 4.5, "velocity.eps1": 0.05, "initial.y": 1.5}
    r = post(client, "api/toml", request_of(session, **changes))
    assert r.status_code == 200 and "attachment" in r.headers["content-disposition"]
    path = tmp_path / "scenario.toml"
    path.write_text(r.text)
    assert main(["check", str(path)]) == 0
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-figures", "-q"]) == 0
    shown, _ = series_of(post(client, "api/run", request_of(session, **changes)).content)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["final"] == shown["final"]
    assert metrics["metrics"]["rms_pos_after"] == shown["metrics"]["rms_pos_after"]


def test_state_offers_the_laws_and_progress(client):
    state = client.get(f"/{TOKEN}/api/state").json()
    assert state["pairs"] == [list(p) for p in LAWS]
    assert state["progress"] == {"done": 2, "total": 2, "current": "", "ready": True, "error": ""}
    assert [s["key"] for s in state["sliders"]["plant"]] == ["mass_scale", "inertia_scale"]
    ismc = {s["key"]: s for s in state["laws"]["velocity"]["ismc"]["sliders"]}
    assert ismc["k1"]["rule"] and not ismc["eps1"]["rule"]


# -- the command line and the Python entry point ---------------------------------------

def _python(code: str, timeout=120):
    proc = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def test_wmrtrack_serve_is_the_function_in_every_import_order():
    start = (f"url = wmrtrack.serve({str(NOMINAL)!r}, laws='ailon+ismc'); import httpx; "
             "assert httpx.get(url + 'api/state').status_code == 200; "
             "assert httpx.get(url.rsplit('/', 2)[0] + '/').status_code == 403; "
             "assert httpx.get(url, headers={'Host': 'rebound.example'}).status_code == 403; "
             "url.stop()")
    _python("import sys, wmrtrack; f = wmrtrack.serve; "
            "assert 'starlette' not in sys.modules and 'numba' not in sys.modules; "
            "import wmrtrack.serve.app; from wmrtrack import serve; "
            "assert wmrtrack.serve is f is serve and f.__module__ == 'wmrtrack.serve.api'; " + start)
    _python("import wmrtrack.serve.command, wmrtrack; from wmrtrack import serve; "
            "assert callable(wmrtrack.serve) and callable(serve); " + start)


def test_cli_bad_inputs_one_line_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(NOMINAL.read_text().replace("a = 2.0", "a = -2.0"))
    for args, words in ((["serve", str(bad), "--no-browser"], f"{bad}:"),
                        (["serve", str(NOMINAL), "--no-browser", "--laws", "ailon"], "STEERING+VELOCITY"),
                        (["serve", str(NOMINAL), "--no-browser", "--laws", "ailon+smc"], "unknown velocity")):
        with pytest.raises(SystemExit) as exit:
            main(args)
        err = capsys.readouterr().err.strip().splitlines()
        assert exit.value.code == 2 and len(err) == 1 and words in err[0], err


def test_cli_port_taken_and_ctrl_c_exit_0(tmp_path):
    from wmrtrack.serve.api import bind

    taken = bind(0)
    try:
        port = taken.getsockname()[1]
        proc = subprocess.run([sys.executable, "-m", "wmrtrack.cli", "serve", str(NOMINAL),
                               "--no-browser", "--laws", "ailon+ismc", "--port", str(port)],
                              check=False, capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2 and f"--port {port}: cannot listen" in proc.stderr
    finally:
        taken.close()
    proc = subprocess.Popen([sys.executable, "-m", "wmrtrack.cli", "serve", str(NOMINAL),
                             "--no-browser", "--laws", "ailon+ismc"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        url = line.split()[2]
        assert url.startswith("http://127.0.0.1:")
        assert httpx.get(url, timeout=10).status_code == 200
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "stopped" in err
    with pytest.raises(httpx.TransportError):
        httpx.get(url, timeout=2)


def test_warm_reports_progress_served_pair_first():
    s = Session(load_scenario(NOMINAL), [("ailon", "ctc"), ("ailon", "ismc")])
    assert s.laws == [("ailon", "ismc"), ("ailon", "ctc")]  # the served scenario's pair first
    assert s.progress() == {"done": 0, "total": 2, "current": "", "ready": False, "error": ""}
    seen = []
    s.warm(lambda done, total, pair: seen.append((done, total, pair, s.progress()["ready"])))
    assert seen == [(1, 2, ("ailon", "ismc"), False), (2, 2, ("ailon", "ctc"), False)]
    assert s.progress()["ready"] and s.progress()["done"] == 2


def test_band_steps_capped():
    from wmrtrack.serve.simulate import BAND_SAMPLES, MAX_BAND_STEPS

    sc = load_scenario(NOMINAL)
    t_final = 1.01 * MAX_BAND_STEPS / BAND_SAMPLES * sc.simulation.dt
    long = sc.replace(simulation=sc.simulation.model_copy(update={"t_final": t_final}))
    with pytest.raises(ScenarioError, match="robot-steps"):
        Session(long, LAWS).band(long)


def test_page_assets_are_local():
    """Offline machines: the page loads nothing from elsewhere (no CDN)."""
    import re
    from importlib import resources

    static = resources.files("wmrtrack.serve") / "static"
    for name in ("index.html", "app.js", "style.css"):
        text = (static / name).read_text(encoding="utf-8")
        assert not re.search(r"(https?:)?//[\w-]+(\.[\w-]+)+", text), name
    assert (static / "index.html").read_text().count('src="app.js"') == 1
