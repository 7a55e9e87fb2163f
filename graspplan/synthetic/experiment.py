"""The seed's experiments reproduced with the synthetic teacher: its Fig. 4 and Fig. 11.

One *trial* of an object: the teacher explores it (:func:`graspplan.synthetic.simulate_stream`,
seed = trial number), the raw stream is converted to object-frame grasps, dwell-filtered,
subsampled to 1500 frames and split 1000/250/250 (:func:`graspplan.learn.streams.convert_stream`),
and the seed's model selection runs (M = 10, Ω = 80, λ = 5 by default). One selection run holds
every structure's best restart, so the *unfiltered* winner (lowest ICL on val2 over all
structures) and the *filtered* winner (the same among structures with ``max(w)/min(w) < λ``)
come from the same fits. Both are scored against the object's reference grasps
(:func:`graspplan.learn.evaluation.score_model`).

- Fig. 4: per-object means over the trials of TP, FP, FN, TPR, PRC and FDR (filtered model).
- Fig. 11: filtered vs unfiltered, per object and pooled, with a paired bootstrap test of each
  mean difference (two-sided p-value).

:func:`write_report` writes Markdown and CSV tables, PNG bar charts and ``summary.json``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from graspplan import __version__
from graspplan._io import atomic_write_bytes, atomic_write_text
from graspplan.errors import InputError
from graspplan.learn.evaluation import paired_bootstrap, score_model
from graspplan.learn.selection import select_model
from graspplan.learn.streams import DEFAULT_MAX_SPEED
from graspplan.synthetic import OBJECTS, get_object, reference_model, simulate

__all__ = [
    "ExperimentSettings",
    "ExperimentResult",
    "run_trial",
    "run_experiment",
    "fig4_table",
    "fig11_table",
    "write_report",
    "redraw_figures",
    "METRICS",
]

#: Columns of the per-trial scores.
METRICS = ("tp", "fp", "fn", "tpr", "prc", "fdr", "clusters")


@dataclass(frozen=True)
class ExperimentSettings:
    """The protocol (defaults: the seed's)."""

    max_clusters: int = 10
    restarts: int = 80
    weight_ratio: float = 5.0
    samples: int = 1500
    duration: float = 300.0  #: teacher trial length [s]
    rate: float = 15.0  #: tracker rate [Hz]
    max_speed: float | None = DEFAULT_MAX_SPEED  #: dwell filter [m/s]; None: off
    workers: int | None = None
    n_boot: int = 10000

    def to_dict(self) -> dict:
        """The settings as a JSON-safe dict."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass
class ExperimentResult:
    """Every trial's scores and the settings."""

    settings: ExperimentSettings
    objects: list[str]
    trials: int
    rows: list[dict] = field(default_factory=list)  #: one per (object, trial, variant)
    elapsed: float = 0.0

    def values(self, obj: str, variant: str, metric: str) -> np.ndarray:
        """Per-trial values (trial order), shape (trials,)."""
        rs = sorted((r for r in self.rows if r["object"] == obj and r["variant"] == variant),
                    key=lambda r: r["trial"])
        return np.array([r[metric] for r in rs], float)


def _row(obj, trial, variant, structure, score, elapsed):
    return {"object": obj, "trial": trial, "variant": variant, "structure": str(structure),
            "clusters": structure.n_components, "tp": score.tp, "fp": score.fp,
            "fn": score.fn, "tpr": score.tpr, "prc": score.prc, "fdr": score.fdr,
            "false_negatives": " ".join(score.false_negatives), "elapsed_s": round(elapsed, 3)}


def run_trial(obj: str, trial: int, settings: ExperimentSettings = ExperimentSettings()):
    """One trial of one object: filtered and unfiltered rows (dicts, see :data:`METRICS`)."""
    t0 = time.perf_counter()
    demos = simulate(obj, seed=trial, n_samples=settings.samples, max_speed=settings.max_speed,
                     duration=settings.duration, rate=settings.rate)
    parts = [demos.subset(s) for s in ("train", "val1", "val2")]
    res = select_model(*parts, max_clusters=settings.max_clusters, restarts=settings.restarts,
                       weight_ratio=settings.weight_ratio, seed=trial, workers=settings.workers)
    ref = reference_model(obj)
    elapsed = time.perf_counter() - t0
    fitted = [r for r in res.results if r.model is not None and np.isfinite(r.icl_val2)]
    unf = min(fitted, key=lambda r: (r.icl_val2, r.structure))
    return [_row(obj, trial, "filtered", res.structure, score_model(res.model, ref), elapsed),
            _row(obj, trial, "unfiltered", unf.structure, score_model(unf.model, ref), elapsed)]


def run_experiment(objects: Sequence[str] | None = None, trials: int = 10,
                   settings: ExperimentSettings = ExperimentSettings(),
                   progress: Callable[[str, int, list], None] | None = None) -> ExperimentResult:
    """Run ``trials`` trials of each object (trial t uses seed t throughout).

    Call it under ``if __name__ == "__main__":`` (model selection uses a process pool).
    """
    objects = list(objects) if objects else list(OBJECTS)
    for o in objects:
        get_object(o)
    if trials < 1:
        raise InputError(f"trials must be >= 1, got {trials}")
    out = ExperimentResult(settings, objects, trials)
    t0 = time.perf_counter()
    for o in objects:
        for t in range(trials):
            rows = run_trial(o, t, settings)
            out.rows.extend(rows)
            if progress is not None:
                progress(o, t, rows)
    out.elapsed = time.perf_counter() - t0
    return out


# --------------------------------------------------------------------------- tables


def fig4_table(result: ExperimentResult) -> list[dict]:
    """Per-object means (and standard deviations) of the filtered model's scores."""
    table = []
    for o in result.objects:
        row = {"object": o, "trials": result.trials,
               "reference": len(get_object(o).grasps)}
        for m in METRICS:
            v = result.values(o, "filtered", m)
            row[m] = float(np.nanmean(v))
            row[m + "_sd"] = float(np.nanstd(v, ddof=1)) if len(v) > 1 else 0.0
        table.append(row)
    return table


def fig11_table(result: ExperimentResult, metrics=("tp", "fp", "fn", "tpr", "prc", "clusters")
                ) -> list[dict]:
    """Filtered vs unfiltered per object and pooled ("all"), with paired bootstrap p-values."""
    table = []
    for i, o in enumerate(result.objects + ["all"]):
        objs = result.objects if o == "all" else [o]
        for j, m in enumerate(metrics):
            a = np.concatenate([result.values(x, "filtered", m) for x in objs])
            b = np.concatenate([result.values(x, "unfiltered", m) for x in objs])
            ok = np.isfinite(a) & np.isfinite(b)
            rng = np.random.default_rng(np.random.SeedSequence(0, spawn_key=(i, j)))
            t = paired_bootstrap(a[ok], b[ok], n_boot=result.settings.n_boot, rng=rng)
            table.append({"object": o, "metric": m, "filtered": t["mean_a"],
                          "unfiltered": t["mean_b"], "diff": t["diff"], "ci_low": t["ci_low"],
                          "ci_high": t["ci_high"], "p": t["p"], "n": int(ok.sum())})
    return table


def _fmt(v, digits=2):
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.{digits}f}"
    return str(v)


def _markdown(rows: list[dict], cols: list[tuple[str, str]], digits=2) -> str:
    head = "| " + " | ".join(h for _, h in cols) + " |"
    sep = "|" + "|".join("---" for _ in cols) + "|"
    body = ["| " + " | ".join(_fmt(r[k], digits) for k, _ in cols) + " |" for r in rows]
    return "\n".join([head, sep] + body) + "\n"


def _csv(rows: list[dict]) -> str:
    out = io.StringIO()
    w = csv.DictWriter(out, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return out.getvalue()


def _label_zero_bars(ax, bars, values, ymax):
    """Write "0" over bars of height 0 (otherwise invisible)."""
    for bar, v in zip(bars, values):
        if v == 0:
            ax.text(bar.get_x() + bar.get_width() / 2, 0.01 * ymax, "0", ha="center",
                    va="bottom", fontsize=8, color=bar.get_facecolor())


def _bar_fig4(table, path):
    from graspplan.viz.plots import pyplot

    plt = pyplot()
    objs = [r["object"] for r in table]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    x = np.arange(len(objs))
    w = 0.27
    ymax0 = max(max(r["reference"], r["tp"] + r["tp_sd"]) for r in table) * 1.15
    for k, (m, c) in enumerate((("tp", "#4f81bd"), ("fp", "#c0504d"), ("fn", "#f0a000"))):
        vals = [r[m] for r in table]
        bars = axes[0].bar(x + (k - 1) * w, vals, w, yerr=[r[m + "_sd"] for r in table],
                           label=m.upper(), color=c, capsize=2)
        _label_zero_bars(axes[0], bars, vals, ymax0)
    axes[0].plot(x, [r["reference"] for r in table], "k_", ms=30, label="reference grasps")
    axes[0].set_xticks(x, objs)
    axes[0].set_ylim(0, ymax0)
    axes[0].set_ylabel("clusters (mean over trials)")
    axes[0].legend(fontsize=8, loc="upper left", markerscale=0.5)
    for k, (m, c) in enumerate((("tpr", "#4f81bd"), ("prc", "#9bbb59"), ("fdr", "#c0504d"))):
        vals = [r[m] for r in table]
        bars = axes[1].bar(x + (k - 1) * w, vals, w, label=m.upper(), color=c)
        _label_zero_bars(axes[1], bars, vals, 1.3)
    axes[1].axhline(0.95, color="k", lw=0.8, ls="--", label="goal 0.95")
    axes[1].set_xticks(x, objs)
    axes[1].set_ylim(0, 1.3)
    axes[1].set_yticks(np.linspace(0, 1, 6))
    axes[1].legend(fontsize=8, loc="upper center", ncol=4)
    fig.suptitle("Fig. 4: learned models vs reference grasps (filtered, λ = 5; "
                 "0 marks a zero bar)")
    fig.tight_layout()
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)


def _bar_fig11(table, path):
    from graspplan.viz.plots import pyplot

    plt = pyplot()
    metrics = ("tp", "fp", "fn", "tpr", "prc")
    objs = list(dict.fromkeys(r["object"] for r in table))
    fig, axes = plt.subplots(1, len(metrics), figsize=(17, 4.6))
    x = np.arange(len(objs))
    for ax, m in zip(axes, metrics):
        rs = {r["object"]: r for r in table if r["metric"] == m}
        fv = [rs[o]["filtered"] for o in objs]
        uv = [rs[o]["unfiltered"] for o in objs]
        top = max(max(fv), max(uv))
        ymax = 1.0 if top <= 0 else top * 1.25
        bf = ax.bar(x - 0.2, fv, 0.4, label="filtered", color="#4f81bd")
        bu = ax.bar(x + 0.2, uv, 0.4, label="unfiltered", color="#999999")
        _label_zero_bars(ax, bf, fv, ymax)
        _label_zero_bars(ax, bu, uv, ymax)
        for xi, o in zip(x, objs):
            p = rs[o]["p"]
            label = "p n/a" if p is None or not math.isfinite(p) else f"p={p:.2g}"
            h = max(rs[o]["filtered"], rs[o]["unfiltered"])
            ax.text(xi, h + 0.07 * ymax, label, ha="center", va="bottom", fontsize=8)
        if top <= 0:
            ax.text(0.5, 0.6, "0 for every object,\nfilter on and off", ha="center",
                    va="center", transform=ax.transAxes, fontsize=9, color="#555555")
        ax.set_ylim(0, ymax)
        ax.set_xticks(x, objs, rotation=30, fontsize=8)
        ax.set_title(m.upper())
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper right", fontsize=9, ncol=2, frameon=False)
    fig.suptitle("Fig. 11: weight-ratio filter on vs off (means over trials; two-sided paired "
                 "bootstrap p-values)")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)


def redraw_figures(folder) -> list[Path]:
    """Redraw fig4.png and fig11.png of a report folder from its ``summary.json``.

    No trial is rerun: the charts are drawn from the saved tables.

    Parameters
    ----------
    folder : str or Path
        A folder written by :func:`write_report`.

    Returns
    -------
    list of Path
        The two PNG files.
    """
    out = Path(folder)
    try:
        summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
        tables = summary["fig4"], summary["fig11"]
    except (OSError, ValueError, KeyError) as e:
        raise InputError(f"{out}: no experiment summary to redraw from ({e})") from None
    files = []
    for name, fn, tab in (("fig4.png", _bar_fig4, tables[0]), ("fig11.png", _bar_fig11,
                                                                 tables[1])):
        buf = io.BytesIO()
        fn(tab, buf)
        files.append(atomic_write_bytes(out / name, buf.getvalue()))
    return files


def write_report(result: ExperimentResult, out_dir, *, command: str | None = None,
                 plots: bool = True) -> list[Path]:
    """Write trials.csv, fig4.{md,csv,png}, fig11.{md,csv,png}, summary.json, README.md.

    Returns
    -------
    list of Path
    """
    out = Path(out_dir)
    if not out.is_dir():
        raise InputError(f"{out}: output folder does not exist")
    f4 = fig4_table(result)
    f11 = fig11_table(result)
    files = []

    def put(name, text):
        files.append(atomic_write_text(out / name, text))

    put("trials.csv", _csv(result.rows))
    put("fig4.csv", _csv(f4))
    put("fig11.csv", _csv(f11))
    cols4 = [("object", "object"), ("reference", "grasps"), ("clusters", "clusters"),
             ("tp", "TP"), ("fp", "FP"), ("fn", "FN"), ("tpr", "TPR"), ("prc", "PRC"),
             ("fdr", "FDR")]
    md4 = ("# Fig. 4: learned models vs the reference grasps\n\n"
           f"Means over {result.trials} trials per object; the filtered model (λ = "
           f"{result.settings.weight_ratio}).\n\n" + _markdown(f4, cols4))
    goal = [r["object"] for r in f4 if r["tpr"] >= 0.95 and r["prc"] >= 0.95]
    md4 += (f"\nGoal TPR ≥ 0.95 and PRC ≥ 0.95 met on {len(goal)} of {len(f4)} objects"
            + (f" ({', '.join(goal)})" if goal else "") + ".\n")
    put("fig4.md", md4)
    cols11 = [("object", "object"), ("metric", "metric"), ("filtered", "filtered"),
              ("unfiltered", "unfiltered"), ("diff", "diff"), ("ci_low", "95% CI low"),
              ("ci_high", "95% CI high"), ("p", "p")]
    md11 = ("# Fig. 11: the weight-ratio filter on vs off\n\n"
            "Means over trials; `diff` = filtered − unfiltered; two-sided paired bootstrap "
            f"test ({result.settings.n_boot} resamples of the per-trial differences, centred "
            "under the null).\n\n" + _markdown(f11, cols11, 3))
    put("fig11.md", md11)
    summary = {"graspplan": __version__, "command": command, "settings": result.settings.to_dict(),
               "objects": result.objects, "trials": result.trials,
               "elapsed_s": round(result.elapsed, 1), "python": platform.python_version(),
               "fig4": f4, "fig11": f11}
    files.append(atomic_write_text(out / "summary.json",
                                   json.dumps(summary, indent=1, allow_nan=True) + "\n"))
    readme = ["# Experiment run", ""]
    if command:
        readme += ["Made by:", "", "```", command, "```", ""]
    readme += [f"graspplan {__version__}, {result.trials} trials × {len(result.objects)} "
               f"objects in {result.elapsed:.0f} s.", "",
               "Settings: " + ", ".join(f"{k}={v}" for k, v in result.settings.to_dict().items()),
               "", md4, md11]
    put("README.md", "\n".join(readme))
    if plots:
        for name, fn, tab in (("fig4.png", _bar_fig4, f4), ("fig11.png", _bar_fig11, f11)):
            buf = io.BytesIO()
            fn(tab, buf)
            files.append(atomic_write_bytes(out / name, buf.getvalue()))
    return files
