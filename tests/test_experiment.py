"""``experiment`` end to end on one trial at a reduced protocol."""

from __future__ import annotations

import csv
import json

import pytest

from graspplan.cli import main
from graspplan.synthetic.experiment import (
    ExperimentSettings,
    fig4_table,
    fig11_table,
    run_experiment,
    write_report,
)

SMALL = ExperimentSettings(max_clusters=4, restarts=6, workers=1, n_boot=500)


@pytest.fixture(scope="module")
def result():
    return run_experiment(["hammer"], 1, SMALL)


def test_one_trial_scores_both_variants(result):
    assert [r["variant"] for r in result.rows] == ["filtered", "unfiltered"]
    for r in result.rows:
        assert r["tp"] + r["fn"] == 3  # the hammer's three reference grasps
        assert r["tp"] + r["fp"] == r["clusters"]
        assert 0.0 <= r["tpr"] <= 1.0
    f = result.rows[0]
    assert f["tp"] == 3 and f["fp"] == 0  # the reduced protocol still finds the hammer


def test_tables(result):
    f4 = fig4_table(result)
    assert len(f4) == 1 and f4[0]["object"] == "hammer" and f4[0]["reference"] == 3
    f11 = fig11_table(result)
    assert {r["object"] for r in f11} == {"hammer", "all"}
    assert all(0 < r["p"] <= 1 for r in f11)


def test_report_files(result, tmp_path):
    pytest.importorskip("matplotlib")
    files = write_report(result, tmp_path, command="graspplan experiment …")
    names = sorted(f.name for f in files)
    assert names == sorted(["trials.csv", "fig4.csv", "fig11.csv", "fig4.md", "fig11.md",
                            "summary.json", "README.md", "fig4.png", "fig11.png"])
    assert (tmp_path / "fig4.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader(open(tmp_path / "trials.csv")))
    assert len(rows) == 2
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["settings"]["restarts"] == 6
    assert "| hammer |" in (tmp_path / "fig4.md").read_text()


def test_cli_end_to_end(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["experiment", "--trials", "1", "--objects", "cylinder", "--max-clusters", "4",
               "--restarts", "4", "--workers", "1", "--no-plots", "-q", "-o", str(out),
               "--json"])
    assert rc == 0
    obj = json.loads(capsys.readouterr().out)
    assert obj["fig4"][0]["object"] == "cylinder"
    assert (out / "fig4.md").exists() and (out / "fig11.csv").exists()
    assert "graspplan experiment" in (out / "README.md").read_text()


def test_cli_bad_input(tmp_path, capsys):
    out = tmp_path / "x"
    assert main(["experiment", "--objects", "teapot", "-o", str(out)]) == 2
    assert "teapot" in capsys.readouterr().err
    assert main(["experiment", "--trials", "0", "-o", str(out)]) == 2
    assert not out.exists()


def test_redraw_from_the_saved_summary(result, tmp_path, capsys):
    """Charts are redrawn from summary.json alone (no trial rerun); zero bars are labelled."""


    write_report(result, tmp_path, command="graspplan experiment …")
    for name in ("fig4.png", "fig11.png"):
        (tmp_path / name).unlink()
    assert main(["experiment", "--redraw", "-o", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert sorted(out["files"]) == sorted(str(tmp_path / n) for n in ("fig11.png", "fig4.png"))
    assert all((tmp_path / n).read_bytes()[:4] == b"\x89PNG" for n in ("fig4.png", "fig11.png"))
    assert main(["experiment", "--redraw", "-o", str(tmp_path / "nothing")]) == 2


def test_zero_bars_are_labelled():
    from graspplan.synthetic.experiment import _label_zero_bars
    from graspplan.viz.plots import pyplot

    plt = pyplot()
    fig, ax = plt.subplots()
    bars = ax.bar([0, 1, 2], [0.0, 0.5, 0.0])
    _label_zero_bars(ax, bars, [0.0, 0.5, 0.0], 1.0)
    assert [t.get_text() for t in ax.texts] == ["0", "0"]
    assert [round(t.get_position()[0]) for t in ax.texts] == [0, 2]
    plt.close(fig)
