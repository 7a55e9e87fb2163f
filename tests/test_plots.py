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
