"""Figures of a model (``graspplan plot``)."""

from __future__ import annotations

import numpy as np
import pytest

from graspplan.cli import main
from graspplan.learn.demos import write_demonstrations
from graspplan.synthetic import reference_model, simulate
from graspplan.viz.plots import girdle_palm_circle, palm_directions

pytest.importorskip("matplotlib")


def test_palm_geometry():
    assert np.allclose(palm_directions([1.0, 0, 0, 0]), [0, 0, 1])
    c = girdle_palm_circle([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])  # turns about x
    assert np.allclose(np.linalg.norm(c, axis=1), 1) and np.allclose(c[:, 0], 0)


def test_plot_cli(tmp_path, capsys):
    model = tmp_path / "hammer.json"
    reference_model("hammer").save(model)
    d = simulate("hammer", seed=0, n_samples=300)
    demos = write_demonstrations(tmp_path / "d.csv", d.poses, d.split, d.label)
    out = tmp_path / "fig.png"
    assert main(["plot", str(model), "--demos", str(demos), "-o", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert main(["plot", str(model), "-o", str(tmp_path / "fig.pdf")]) == 2
    assert main(["plot", str(tmp_path / "none.json"), "-o", str(out)]) == 2
    assert "none.json" in capsys.readouterr().err


def test_legend_clear_of_every_tick_label_and_a_b_pairs_apart():
    """The spray bottle: the legend sits below both panels (it used to cover the right
    panel's tick labels), and its a/b pairs, which share a palm direction, are told apart by
    opposite closing-direction ticks."""
    from graspplan.model import load_model, resolve_model_path
    from graspplan.viz.plots import closing_directions, plot_model, pyplot

    model = load_model(resolve_model_path("spray_bottle"))
    fig = plot_model(model)
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    legend = fig.legends[0].get_window_extent(r)
    for ax in fig.axes:
        box = ax.get_tightbbox(r)  # the axes with their tick and axis labels
        assert not legend.overlaps(box) and legend.y1 <= box.y0 + 1, (legend, box)
    pyplot().close(fig)
    for pair in (("top-a", "top-b"), ("bottom-a", "bottom-b")):
        a, b = (model.cluster(n).orientation.mode for n in pair)
        assert palm_directions(a) @ palm_directions(b) > 0.95  # one palm direction …
        assert closing_directions(a) @ closing_directions(b) < -0.9  # … opposite closing
    assert np.allclose(closing_directions([1.0, 0, 0, 0]), [0, 1, 0])
