"""The mission plot (PNG written, the drawn path is the mission's) and the CLI pieces."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.image import imread
from rich.console import Console

from auvtrack.cli.missions import list_missions, plot_mission_file
from auvtrack.guidance import load_mission, shipped_missions
from auvtrack.plots.mission import mission_figure, plot_mission

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_plot_mission_writes_a_png_of_the_figure_size(tmp_path: Path) -> None:
    mission = load_mission("sampling")
    out = plot_mission(mission, tmp_path / "sub" / "sampling.png", dpi=50)
    assert out == tmp_path / "sub" / "sampling.png"
    assert out.read_bytes()[:8] == PNG_SIGNATURE
    height, width = imread(out).shape[:2]
    fig = mission_figure(mission)
    w_in, h_in = fig.get_size_inches()
    assert (width, height) == (round(w_in * 50), round(h_in * 50))


def test_the_figure_draws_the_reference_path_in_ned_with_depth_down() -> None:
    mission = load_mission("sampling")
    fig = mission_figure(mission, n_samples=500)
    ax = fig.axes[0]
    line = ax.get_lines()[0]
    x, y, z = line.get_data_3d()
    eta, _, _ = mission.evaluate_many(np.linspace(mission.t_start, mission.t_end, 500))
    np.testing.assert_allclose(np.c_[x, y, z], eta[:, :3])
    z_lo, z_hi = ax.get_zlim()
    assert z_lo > z_hi  # inverted: depth grows downwards
    labels = {t.get_text() for t in ax.get_legend().get_texts()}
    assert {"sample pickup", "sloshing starts", "sloshing ends"} <= labels


def test_plot_mission_file_into_a_directory(tmp_path: Path) -> None:
    out = plot_mission_file("excitation", tmp_path)
    assert out == tmp_path / "excitation.png"
    assert out.read_bytes()[:8] == PNG_SIGNATURE


def test_list_missions_has_one_row_per_shipped_mission() -> None:
    table = list_missions()
    shipped = shipped_missions()
    assert table.row_count == len(shipped)
    columns = {c.header: list(c.cells) for c in table.columns}
    names = columns["name"]
    assert names == list(shipped)
    for i, name in enumerate(names):
        m = load_mission(name)
        assert float(columns["duration \\[s]"][i]) == round(m.duration, 1)
        assert int(columns["waypoints"][i]) == m.n_waypoints
    console = Console(width=200, record=True)
    console.print(table)
    rendered = console.export_text()
    assert "duration [s]" in rendered
    assert "2 sample, 1 slosh" in rendered
