"""The figures and the animation of one run: the files, their size and frame
count, their content (not blank, the robot drawn, units on the axes, the log
and boundary-layer panels), and Result.plot/animate/to_csv/to_pandas."""

from __future__ import annotations

import csv
import sys

import numpy as np
import pytest
from PIL import Image

from wmrtrack import Scenario, simulate
from wmrtrack.report.animation import frame_plan
from wmrtrack.report.plots import DPI, ROBOT_STYLE, RUN_FIGURES, _save, run_figures
from wmrtrack.scenario.tables import Simulation
from wmrtrack.engine.channels import CHANNELS
from wmrtrack.laws.velocity import CTC

T_FINAL = 8.0


@pytest.fixture(scope="module")
def result():
    return simulate(Scenario(simulation=Simulation(t_final=T_FINAL, dt=0.002)))


def _rgb(path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGB")).astype(int)


def _count_color(img: np.ndarray, hex_color: str, tol: int = 12) -> int:
    target = np.array([int(hex_color[i:i + 2], 16) for i in (1, 3, 5)])
    return int(np.sum(np.all(np.abs(img - target) <= tol, axis=-1)))


def test_plot_writes_four_pngs_of_the_figure_size_not_blank(result, tmp_path):
    folder = tmp_path / "new" / "figs"
    paths = result.plot(folder)  # creates the folder
    assert sorted(p.name for p in paths) == sorted(RUN_FIGURES)
    figs = run_figures(result)
    for p in paths:
        w_in, h_in = figs[p.name].get_size_inches()
        img = Image.open(p)
        assert img.size == (round(w_in * DPI), round(h_in * DPI))
        rgb = _rgb(p)
        codes = (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]
        assert rgb.std() > 20 and len(np.unique(codes)) > 200


def test_path_png_shows_the_robot_outlines(result, tmp_path):
    path = _save(RUN_FIGURES["path.png"](result), tmp_path, "path.png")
    img = _rgb(path)
    body = _count_color(img, ROBOT_STYLE["body"]["fc"])
    assert body > 100  # the body fill of several outlines
    fig = RUN_FIGURES["path.png"](result)
    ax = fig.axes[0]
    assert len(ax.patches) == 7 * len(ROBOT_STYLE)  # 7 outlines: body, 2 wheels, heading
    labels = {t.get_text() for t in ax.get_legend().get_texts()}
    assert {"reference", "robot", "robot start", "robot end"} <= labels
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"


def test_every_axis_has_units(result):
    for name, fig in run_figures(result).items():
        for ax in fig.axes:
            assert "[" in ax.get_ylabel(), (name, ax.get_ylabel())
            if ax.get_xlabel():
                assert ax.get_xlabel() in ("t [s]", "x [m]"), (name, ax.get_xlabel())


def test_errors_have_a_log_magnitude_panel_with_all_five(result):
    fig = RUN_FIGURES["errors.png"](result)
    logs = [ax for ax in fig.axes if ax.get_yscale() == "log"]
    assert len(logs) == 1 and len(logs[0].get_lines()) == 5
    linear = [ax for ax in fig.axes if ax.get_yscale() == "linear"]
    assert sum(len(ax.get_lines()) - 1 for ax in linear) == 5  # minus each zero line


def test_controls_draw_the_boundary_layer(result):
    eps1, eps2 = result.gains["eps1"], result.gains["eps2"]
    fig = RUN_FIGURES["controls.png"](result)
    zooms = [ax for ax in fig.axes if "zoom" in ax.get_ylabel()]
    assert [tuple(np.round(ax.get_ylim(), 12)) for ax in zooms] == [(-4 * eps1, 4 * eps1),
                                                                     (-4 * eps2, 4 * eps2)]
    for ax, eps in zip(zooms, (eps1, eps2)):
        (band,) = ax.patches
        if hasattr(band, "get_height"):  # a Rectangle (matplotlib >= 3.9)
            lo, hi = band.get_y(), band.get_y() + band.get_height()
        else:
            lo, hi = band.get_xy()[:, 1].min(), band.get_xy()[:, 1].max()
        assert np.isclose(lo, -eps) and np.isclose(hi, eps)
    logs = [ax for ax in fig.axes if ax.get_yscale() == "log"]
    levels = sorted(line.get_ydata()[0] for ax in logs for line in ax.get_lines()
                    if len(set(line.get_ydata())) == 1)
    assert levels == [eps1, eps2]
    titles = " ".join(ax.get_title() for ax in fig.axes)
    assert "Wheel torques" in titles and "u1, u2" in titles


def test_ctc_controls_have_no_boundary_layer():
    r = simulate(Scenario(velocity=CTC(), simulation=Simulation(t_final=2.0, dt=0.01)))
    fig = RUN_FIGURES["controls.png"](r)
    assert not any("zoom" in ax.get_ylabel() for ax in fig.axes)
    assert any("no sliding surface" in ax.get_title() for ax in fig.axes)


def test_animation_gif_frames_size_and_motion(result, tmp_path):
    path = result.animate(tmp_path / "run.gif", fps=10, max_frames=40, dpi=50, size=(4.0, 3.0))
    times, speedup = frame_plan(T_FINAL, 10, 40)
    assert speedup == 2.5 and len(times) <= 40
    gif = Image.open(path)
    assert gif.format == "GIF" and gif.size == (200, 150)
    assert gif.n_frames == len(times)
    assert b"2.5x real time" in gif.info.get("comment", b"")
    gif.seek(0)
    first = np.asarray(gif.convert("RGB")).astype(int)
    gif.seek(gif.n_frames - 1)
    last = np.asarray(gif.convert("RGB")).astype(int)
    assert first.std() > 20  # not blank
    assert np.abs(first - last).sum(axis=-1).astype(bool).sum() > 200  # the robot moved


def test_frame_plan_real_time_when_short_and_nice_speedups_when_long():
    times, speedup = frame_plan(5.0, fps=20, max_frames=150)
    assert speedup == 1 and len(times) == 101 and times[-1] == 5.0
    for t_final in (30.0, 100.0, 999.0, 5e4):
        times, speedup = frame_plan(t_final, fps=20, max_frames=150)
        assert len(times) <= 150 and times[-1] == pytest.approx(t_final)
        mantissa = speedup / 10 ** np.floor(np.log10(speedup))
        assert any(np.isclose(mantissa, k) for k in (1, 2, 2.5, 4, 5, 8, 10))


def test_to_csv_round_trips_every_channel(result, tmp_path):
    path = result.to_csv(tmp_path / "ts.csv")
    with path.open() as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == CHANNELS
    assert len(rows) - 1 == len(result.t) == round(T_FINAL / 0.002) + 1
    table = np.array(rows[1:], dtype=float)
    for q, name in enumerate(CHANNELS):
        assert np.array_equal(table[:, q], result[name]), name


def test_to_pandas_and_its_message_without_pandas(result, monkeypatch):
    frame = result.to_pandas()
    assert tuple(frame.columns) == CHANNELS
    assert np.array_equal(frame["omega_e"].to_numpy(), result["omega_e"])
    monkeypatch.setitem(sys.modules, "pandas", None)  # as if not installed
    with pytest.raises(ImportError, match=r"pip install 'wmrtrack\[pandas\]'"):
        result.to_pandas()


def test_plot_without_folder_returns_the_figures(result):
    figs = result.plot()
    assert set(figs) == set(RUN_FIGURES)
    assert all(hasattr(f, "savefig") for f in figs.values())
