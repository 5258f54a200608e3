"""Monte Carlo and tuning over the float parameters of RPP and LQR on a path.

``[montecarlo.vary]`` and ``[tune.params]`` reach ``steering.*`` of both laws:
each drawn robot is the single run of its own scenario (the path metrics
included), the draws change the law, and a tuning over RPP's lookahead
writes a runnable tuned scenario inside its bounds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from cli_utils import invoke

from wmrtrack import simulate
from wmrtrack.scenario.scenario import load_scenario, parse_scenario
from wmrtrack.studies.montecarlo import monte_carlo, sample_scenario

PATH_KEYS = ("t_goal", "cross_track_rms", "cross_track_max", "heading_error_rms", "along_track_lag_rms")


def sine_points():
    x = np.arange(0.0, 8.0 + 1e-9, 0.05)
    return np.column_stack([x, np.sin(0.5 * x) + 0.5 * x + 1.0]).tolist()


def scenario(steering: dict, vary: dict, samples=6, plant=None, **extra):
    data = {
        "reference": {"type": "path", "points": sine_points(), "speed": 0.5},
        "initial": {"on_path": True},
        "steering": steering,
        "simulation": {"t_final": 25.0, "dt": 0.01, "t_settle": 2.0},
        "montecarlo": {"samples": samples, "seed": 11, "vary": vary},
        **extra,
    }
    data["plant"] = plant or {"type": "kinematic"}
    return parse_scenario(data)


def same(a, b):
    return a == b or (a is None and (b is None or math.isnan(b))) or (math.isnan(a) and b is None)


@pytest.mark.parametrize(
    "steering,vary",
    [
        (
            {"type": "rpp"},
            {
                "steering.lookahead_dist": {"uniform": [0.4, 0.9]},
                "steering.max_linear_vel": {"uniform": [0.35, 0.6]},
            },
        ),
        (
            {"type": "lqr"},
            {"steering.q_y": {"uniform": [1.0, 30.0]}, "steering.r_omega": {"uniform": [0.3, 3.0]}},
        ),
    ],
)
def test_each_drawn_robot_is_the_single_run_of_its_scenario(steering, vary):
    sc = scenario(steering, vary)
    mc = monte_carlo(sc, threads=2)
    assert mc.ok.all()
    for s in range(mc.samples):
        one = simulate(sample_scenario(sc, mc.keys, mc.values[s]))
        for key in PATH_KEYS:
            assert same(one.metrics[key], float(mc.results[key][s])), (s, key)
    cross = mc.results["cross_track_rms"]
    assert np.isfinite(cross).all() and len(set(cross.tolist())) == mc.samples  # the draws change the law
    lag = mc.results["along_track_lag_rms"]
    assert np.isnan(lag).all() if steering["type"] == "rpp" else np.isfinite(lag).all()


def test_rpp_on_the_eq_3_plant_varies_too():
    sc = scenario(
        {"type": "rpp"},
        {
            "steering.rotate_to_heading_angular_vel": {"uniform": [1.0, 2.0]},
            "plant.mass_scale": {"uniform": [0.9, 1.1]},
        },
        samples=3,
        plant={"mass_scale": 1.0},
        velocity={"type": "pi"},
    )
    mc = monte_carlo(sc, threads=2)
    assert mc.ok.all() and np.isfinite(mc.results["t_goal"]).all()


def test_tuning_rpps_lookahead_writes_a_tuned_scenario_inside_its_bounds(tmp_path):
    sc = scenario({"type": "rpp"}, {"steering.max_linear_vel": {"uniform": [0.4, 0.5]}}, samples=2)
    text = sc.to_toml() + (
        '\n[tune]\nobjective = "cross_track_rms"\nstatistic = "max"\nsamples = 2\nbudget = 6\npopsize = 3\n'
        "confirm = 2\nleaders = 1\nholdout = 2\n\n"
        '[tune.params]\n"steering.lookahead_dist" = [0.35, 0.85]\n'
    )
    path = tmp_path / "tune.toml"
    path.write_text(text)
    out = tmp_path / "out"
    r = invoke("tune", path, "--out", out, "--threads", 2, "-q")
    assert r.code == 0, r.err
    tuned = load_scenario(out / "tuned.toml")
    assert 0.35 <= tuned.steering.lookahead_dist <= 0.85
    assert tuned.steering.lookahead_dist != sc.steering.lookahead_dist
    header = (out / "history.csv").read_text().splitlines()[0]
    assert "steering.lookahead_dist" in header
