"""Pictures: the observation's colours, images show real values, plans draw their path, PNGs are written."""

import matplotlib.image as mpimg
import numpy as np
import pytest

from vin_jax import plotting


def _map():
    obstacles = np.zeros((6, 6), bool)
    obstacles[2, 1:5] = True
    return obstacles, np.array([0, 0]), np.array([5, 5])


def test_observation_colours_follow_the_paper():
    obstacles, start, goal = _map()
    img = plotting.observation_rgb(obstacles, start, goal)
    np.testing.assert_allclose(img[0, 0], (0.9, 0.1, 0.1))  # agent red
    np.testing.assert_allclose(img[5, 5], (0.1, 0.2, 0.9))  # goal blue
    np.testing.assert_allclose(img[2, 3], (0.1, 0.6, 0.2))  # obstacle green
    np.testing.assert_allclose(img[4, 0], (1, 1, 1))  # free white


def test_value_image_keeps_real_values_and_a_colour_bar():
    obstacles, start, goal = _map()
    value = -np.arange(36.0).reshape(6, 6)
    fig = plotting.plot_image(value, obstacles, title="V", marks={"agent": start})
    main, bar = fig.axes  # the image and its colour bar
    np.testing.assert_array_equal(main.images[0].get_array(), value)
    assert bar.get_ylim() == (-35.0, 0.0)


def test_plan_draws_its_path_and_option_boundaries(tmp_path):
    obstacles, start, goal = _map()
    path = np.array([[0, 0], [1, 1], [1, 2], [1, 3], [1, 4], [2, 5], [3, 5], [4, 5], [5, 5]])
    title = "a long title " * 8 + "\n" + " > ".join(["room1->room2"] * 5)
    fig = plotting.plot_plan(obstacles, path, start, goal, title=title, boundaries=[0, 4])
    ax = fig.axes[0]
    np.testing.assert_array_equal(ax.lines[0].get_xdata(), path[:, 1])
    np.testing.assert_array_equal(ax.lines[0].get_ydata(), path[:, 0])
    np.testing.assert_array_equal(ax.collections[0].get_offsets(), path[[0, 4]][:, ::-1])
    out = plotting.save(fig, tmp_path / "sub" / "plan.png")
    png = mpimg.imread(out)
    # The long title is kept: the PNG is widened to hold it, beyond the 4.5-inch figure at 110 dpi.
    assert png.shape[1] > 4.5 * 110 and len(np.unique(png.reshape(-1, png.shape[-1]), axis=0)) > 3


def test_curves_are_drawn_as_the_expanding_mean():
    fig = plotting.plot_curves({"a": [0.0, 1.0, 0.5]}, "success")
    np.testing.assert_allclose(fig.axes[0].lines[0].get_ydata(), [0.0, 0.5, 0.5])
    fig = plotting.plot_curves({"a": [0.0, 1.0, 0.5]}, "success", expanding_mean=False)
    np.testing.assert_allclose(fig.axes[0].lines[0].get_ydata(), [0.0, 1.0, 0.5])


def test_kernels_show_one_column_per_q_channel():
    kr = np.random.default_rng(0).normal(size=(3, 3, 1, 8))
    fig = plotting.plot_kernels(kr, -kr)
    assert len(fig.axes) == 2 * 8 + 1  # two rows of 8 and the shared colour bar
    np.testing.assert_array_equal(fig.axes[0].images[0].get_array(), kr[:, :, 0, 0])


def test_curves_use_the_given_x_values_and_check_their_length():
    fig = plotting.plot_curves({"a": [0.1, 0.2]}, "s", expanding_mean=False, x={"a": [0.5, 1.0]})
    np.testing.assert_allclose(fig.axes[0].lines[0].get_xdata(), [0.5, 1.0])
    with pytest.raises(ValueError, match=r"x\['a'\]: expected 2 values"):
        plotting.plot_curves({"a": [0.1, 0.2]}, "s", x={"a": [1.0]})


def test_clusters_draw_the_grid_the_entrances_on_the_map_and_the_plan():
    obstacles = np.zeros((20, 20), bool)
    nodes = np.array([[3, 7], [7, 3], [25, 25]])  # the last one in the padding: not drawn
    path = np.array([[0, 0], [1, 1], [2, 2]])
    fig = plotting.plot_clusters(obstacles, 8, nodes, path, title="c")
    ax = fig.axes[0]
    grid = [ln for ln in ax.lines if ln.get_color() == "tab:blue"]
    assert len(grid) == 4  # at 8 and 16, in both directions
    entrances = ax.collections[0].get_offsets()
    np.testing.assert_array_equal(np.asarray(entrances), [[7, 3], [3, 7]])  # (x, y) = (col, row)
    plan = [ln for ln in ax.lines if ln.get_color() == "tab:red"][0]
    np.testing.assert_array_equal(plan.get_xdata(), path[:, 1])
