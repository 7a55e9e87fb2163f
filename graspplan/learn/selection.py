"""Model selection (seed §3.2): every structure up to M clusters, Ω restarts each, ICL, λ filter.

A *structure* is a number of clusters m and how many of them are girdle (0..m); for M = 10
there are 65. Each is fitted Ω times by EM on the training set from different k-means
initialisations; the best restart of a structure is the one with the best ICL on validation
set 1; the structures are compared by ICL on validation set 2; a structure whose weights have
``max(w) / min(w) >= λ`` is discarded.

ICL (Biernacki, Celeux & Govaert 2000) is used in its "ICL-BIC" MAP form by default,
``ICL = −2 [log L − ½ ν log n − EC]`` with ``EC = −Σ_n log t_{n,ẑ_n}`` and ``n`` the size of
the set it is evaluated on (lower is better); ``icl_form="soft"`` uses the entropy of the soft
responsibilities instead.

Speed: the structures of one size m form one work unit, whose (m + 1)·Ω fits run as one EM
batch (see ``graspplan.learn._batch_em``) in single precision, the structures of one size
starting from the same Ω k-means partitions; each structure's best restart
is then polished by EM in double precision before it is scored. Units run in parallel through
an executor; each unit's randomness comes from ``SeedSequence(seed, spawn_key=(m,))``, so the
result does not depend on the executor or the number of workers.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from graspplan.errors import InputError
from graspplan.learn import _batch_em as bem
from graspplan.learn.distributions import KAPPA_MAX, check_kappa_method
from graspplan.learn.mixture import PoseMixture, check_poses, icl_from_terms
from graspplan.parallel import make_executor

__all__ = [
    "Structure",
    "StructureResult",
    "SelectionResult",
    "all_structures",
    "select_model",
    "DEFAULTS",
]

#: The seed's protocol.
DEFAULTS = {"max_clusters": 10, "restarts": 80, "weight_ratio": 5.0}


@dataclass(frozen=True, order=True)
class Structure:
    """m clusters, the first ``n_girdle`` of them girdle, the rest Dimroth-Watson."""

    n_components: int
    n_girdle: int

    @property
    def n_watson(self) -> int:
        """How many clusters are Dimroth-Watson."""
        return self.n_components - self.n_girdle

    @property
    def n_parameters(self) -> int:
        """ν = 9 m + 4 n_watson + 5 n_girdle + (m − 1)."""
        return int(bem.n_parameters(np.arange(self.n_components) < self.n_girdle))

    def __str__(self) -> str:
        return f"{self.n_girdle}G+{self.n_watson}W"


def all_structures(max_clusters: int) -> list[Structure]:
    """Every structure with 1..M clusters and 0..m girdle components (M(M+3)/2 of them)."""
    if max_clusters < 1:
        raise InputError(f"max_clusters must be >= 1, got {max_clusters}")
    return [Structure(m, g) for m in range(1, max_clusters + 1) for g in range(m + 1)]


@dataclass
class StructureResult:
    """How one structure fared."""

    structure: Structure
    skipped: str | None = None  #: why it was not fitted (too few samples), else None
    icl_val1: float = np.inf  #: ICL of its best restart on validation set 1
    icl_val2: float = np.inf  #: ICL of that restart on validation set 2
    weight_ratio: float = np.inf  #: max(w) / min(w) of that restart
    filtered: bool = False  #: discarded by the weight-ratio filter
    restarts: int = 0
    converged: int = 0  #: restarts that converged within max_iter
    n_iter: NDArray = field(default_factory=lambda: np.zeros(0, int))  #: (restarts,) EM steps
    train_log_likelihood: float = -np.inf  #: mean per sample, best restart
    model: PoseMixture | None = None

    def to_dict(self) -> dict:
        """JSON-safe summary (infinite values become None)."""

        def num(v):
            return None if v is None or not np.isfinite(v) else float(v)

        return {
            "clusters": self.structure.n_components,
            "girdle": self.structure.n_girdle,
            "watson": self.structure.n_watson,
            "skipped": self.skipped,
            "icl_val1": num(self.icl_val1),
            "icl_val2": num(self.icl_val2),
            "weight_ratio": num(self.weight_ratio),
            "filtered": bool(self.filtered),
            "restarts": int(self.restarts),
            "converged": int(self.converged),
            "train_log_likelihood": num(self.train_log_likelihood),
        }


@dataclass
class SelectionResult:
    """The chosen model and the whole table of structures."""

    model: PoseMixture
    structure: Structure
    results: list[StructureResult]
    settings: dict
    elapsed: float  #: wall time [s]

    @property
    def fits(self) -> int:
        """EM fits run."""
        return sum(r.restarts for r in self.results)

    def table(self) -> list[dict]:
        """Every structure's summary (:meth:`StructureResult.to_dict`), structure order."""
        return [r.to_dict() for r in self.results]


# ----------------------------------------------------------------------------- the work unit


@dataclass(frozen=True)
class _UnitTask:
    m: int
    girdle_counts: tuple[int, ...]
    restarts: int
    seed: int
    tol: float
    max_iter: int
    reg_covar: float
    kappa_max: float
    kappa_method: str
    icl_form: str
    single_precision: bool


def _fit_unit(task: _UnitTask, X_train, X_val1, X_val2, center):
    """Fit every structure of size m (Ω restarts each) as one batch; score on val1/val2.

    Returns a list of dicts, one per girdle count, with plain arrays (cheap to pickle).
    """
    m, om = task.m, task.restarts
    gs = task.girdle_counts
    girdle = np.concatenate([np.broadcast_to(np.arange(m) < g, (om, m)) for g in gs])
    rng = np.random.default_rng(np.random.SeedSequence(task.seed, spawn_key=(m,)))
    F64 = bem.pose_features(X_train, center)
    F = F64.astype(np.float32) if task.single_precision else F64
    kw: dict[str, Any] = dict(reg_covar=task.reg_covar, kappa_max=task.kappa_max,
                              kappa_method=task.kappa_method)
    init = bem.kmeans_init(F, X_train, girdle, rng, share=len(gs), **kw)
    res = bem.run_em(F, init, tol=task.tol, max_iter=task.max_iter, **kw)
    V1 = bem.pose_features(X_val1, center)
    V2 = bem.pose_features(X_val2, center)
    nu = bem.n_parameters(girdle)
    tot, mp, ent = bem.score_batch(V1, res.params)
    icl1 = icl_from_terms(tot, mp, ent, nu, len(X_val1), task.icl_form)
    icl1[~np.isfinite(icl1)] = np.inf
    best = np.array([i * om + int(np.argmin(icl1[i * om:(i + 1) * om])) for i in range(len(gs))])
    # polish each structure's best restart in double precision, then score it
    pol = bem.run_em(F64, res.params.take(best), tol=task.tol, max_iter=task.max_iter, **kw)
    tot1, mp1, ent1 = bem.score_batch(V1, pol.params)
    tot2, mp2, ent2 = bem.score_batch(V2, pol.params)
    icl1b = icl_from_terms(tot1, mp1, ent1, nu[best], len(X_val1), task.icl_form)
    icl2b = icl_from_terms(tot2, mp2, ent2, nu[best], len(X_val2), task.icl_form)
    out = []
    for i, g in enumerate(gs):
        sl = slice(i * om, (i + 1) * om)
        out.append({
            "g": g,
            "params": pol.params.take([i]),
            "icl_val1": float(icl1b[i]),
            "icl_val2": float(icl2b[i]),
            "n_iter": res.n_iter[sl] + 0,
            "converged": int(np.sum(res.converged[sl])),
            "train_ll": float(pol.log_likelihood[i]),
            "polish_converged": bool(pol.converged[i]),
            "polish_iter": int(pol.n_iter[i]),
        })
    return out


def _min_samples(s: Structure) -> int:
    """Fewest training samples a structure needs: at least as many as free parameters."""
    return s.n_parameters


def select_model(
    train,
    val1,
    val2,
    *,
    max_clusters: int = 10,
    restarts: int = 80,
    weight_ratio: float | None = 5.0,
    seed: int = 0,
    workers: int | None = 1,
    executor: str = "process",
    tol: float = 1e-3,
    max_iter: int = 100,
    reg_covar: float = 1e-7,
    kappa_max: float = KAPPA_MAX,
    kappa_method: str = "exact",
    icl_form: str = "map",
    single_precision: bool = True,
    progress: Callable[[int, int, StructureResult, StructureResult | None], None] | None = None,
) -> SelectionResult:
    """Choose a pose mixture by the seed's protocol.

    Parameters
    ----------
    train, val1, val2 : array_like of shape (n, 7)
        Poses ``[x, y, z, qw, qx, qy, qz]``.
    max_clusters : int
        M: every structure with 1..M clusters is tried.
    restarts : int
        Ω: EM initialisations per structure.
    weight_ratio : float or None
        λ: discard structures with ``max(w)/min(w) >= λ``; None turns the filter off.
    seed : int
        Seeds every initialisation; the result is byte-identical for the same data and seed.
    workers : int or None
        Processes (None: every CPU). The result does not depend on it. With one worker (the
        default) the process executor runs the work in this process, so a script needs no
        ``if __name__ == "__main__":`` guard.
    executor : {"process", "serial", "ray"}
    tol, max_iter, reg_covar, kappa_max, kappa_method
        EM settings (see :class:`PoseMixture`).
    icl_form : {"map", "soft"}
    single_precision : bool
        Run the restarts in float32 (the chosen restarts are polished in float64).
    progress : callable(done, total, result, best_so_far), optional
        Called as each structure finishes.

    Returns
    -------
    SelectionResult
    """
    t0 = time.perf_counter()
    train = check_poses(train, what="train split")
    val1 = check_poses(val1, what="val1 split")
    val2 = check_poses(val2, what="val2 split")
    if restarts < 1:
        raise InputError(f"restarts must be >= 1, got {restarts}")
    if weight_ratio is not None and not weight_ratio > 1:
        raise InputError(f"weight_ratio must be > 1 (or None for no filter), got {weight_ratio}")
    check_kappa_method(kappa_method)
    if icl_form not in ("map", "soft"):
        raise InputError(f"unknown icl_form {icl_form!r}; choose 'map' or 'soft'")
    structures = all_structures(max_clusters)
    results = {s: StructureResult(s) for s in structures}
    by_size: dict[int, list[int]] = {}
    for s in structures:
        need = _min_samples(s)
        if len(train) < need or len(train) < s.n_components:
            results[s].skipped = (f"needs at least {need} training samples "
                                  f"(its free parameters), has {len(train)}")
        else:
            by_size.setdefault(s.n_components, []).append(s.n_girdle)
    center = train[:, :3].mean(axis=0)
    tasks = [
        _UnitTask(m, tuple(gs), restarts, seed, tol, max_iter, reg_covar, kappa_max,
                  kappa_method, icl_form, single_precision)
        for m, gs in sorted(by_size.items(), key=lambda kv: -kv[0] * len(kv[1]))
    ]
    done = sum(r.skipped is not None for r in results.values())
    best: StructureResult | None = None
    with contextlib.ExitStack() as stack:
        if executor == "process" and workers == 1:
            # one worker: run here, no pool to start (a script needs no __main__ guard); one
            # BLAS thread, as in a worker process, so the result is the same bytes
            executor = "serial"
            stack.enter_context(threadpool_limits(limits=1))
        ex = stack.enter_context(make_executor(executor, workers))
        futures = {ex.submit(_fit_unit, t, train, val1, val2, center): t for t in tasks}
        from concurrent.futures import as_completed

        for fut in as_completed(futures):
            task = futures[fut]
            for item in fut.result():
                s = Structure(task.m, item["g"])
                r = results[s]
                p = item["params"]
                model = _mixture_from_params(p, center, item, tol=tol, max_iter=max_iter,
                                             reg_covar=reg_covar, kappa_max=kappa_max,
                                             kappa_method=kappa_method)
                w = p.weights[0]
                r.icl_val1 = item["icl_val1"]
                r.icl_val2 = item["icl_val2"]
                r.weight_ratio = float(w.max() / w.min()) if w.min() > 0 else np.inf
                r.filtered = weight_ratio is not None and r.weight_ratio >= weight_ratio
                r.restarts = restarts
                r.converged = item["converged"]
                r.n_iter = item["n_iter"]
                r.train_log_likelihood = item["train_ll"]
                r.model = model
                done += 1
                if not r.filtered and np.isfinite(r.icl_val2) and (
                        best is None or _better(r, best)):
                    best = r
                if progress is not None:
                    progress(done, len(structures), r, best)
    ordered = [results[s] for s in structures]
    # the winner is recomputed from the ordered table: independent of completion order
    candidates = [r for r in ordered if r.model is not None and not r.filtered
                  and np.isfinite(r.icl_val2)]
    if not candidates:
        raise InputError("no structure could be fitted: too few training samples "
                         f"({len(train)}) or every fit failed")
    winner = min(candidates, key=lambda r: (r.icl_val2, r.structure))
    settings = {
        "max_clusters": max_clusters, "restarts": restarts, "weight_ratio": weight_ratio,
        "criterion": "ICL", "icl_form": icl_form, "seed": seed, "tol": tol,
        "max_iter": max_iter, "reg_covar": reg_covar, "kappa_max": kappa_max,
        "kappa_method": kappa_method,
    }
    assert winner.model is not None  # candidates hold fitted structures only
    return SelectionResult(winner.model, winner.structure, ordered, settings,
                           time.perf_counter() - t0)


def _better(a: StructureResult, b: StructureResult) -> bool:
    return (a.icl_val2, a.structure) < (b.icl_val2, b.structure)


def _mixture_from_params(p: bem.Params, center, item, **kwargs) -> PoseMixture:
    return PoseMixture.from_batch_params(p, center, converged=item["polish_converged"],
                                         n_iter=item["polish_iter"],
                                         lower_bound=item["train_ll"], **kwargs)
