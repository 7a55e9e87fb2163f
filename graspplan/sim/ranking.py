"""How ``select`` uses a model's experience: which clusters it offers, and in which order.

:func:`executable_clusters` keeps the clusters a parallel jaw can execute (the experience
entry's ``executable``: some trial executed it and it fits the stroke with clearance,
:mod:`graspplan.sim.trials`), the *recommended* ones first.

:func:`rank_by_experience` ranks the feasible candidates by

    rank score = p(firm) × the density's quantile in the candidate's cluster,

``p(firm)`` the cluster's success model (:mod:`graspplan.sim.success`) and the quantile the
fraction of the cluster's own samples that are less dense than the candidate (0 … 1; from the
``log_density_quantiles`` that ``refine`` stores per cluster, :func:`density_quantiles`). The
raw density is a 7-D pdf that varies over orders of magnitude between candidates, so a product
with it would rank by density alone; the quantile keeps "a typical demonstrated grasp" on the
same 0 … 1 scale as the probability. Candidates whose p(firm) falls more than
:data:`FIRM_SHORTFALL` (relative) below the best candidate's are dropped: the ranking trades
typicality only among grasps about as likely to hold firmly as the best one.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from graspplan.sim.success import firm_probability

__all__ = ["executable_clusters", "rank_by_experience", "density_quantiles",
           "density_quantile", "FIRM_SHORTFALL", "QUANTILE_LEVELS", "REFERENCE_SAMPLES"]

#: A candidate is kept when its p(firm) is at least (1 − this) × the best candidate's.
FIRM_SHORTFALL = 0.1
#: The levels (21,) at which a cluster's log-density quantiles are stored.
QUANTILE_LEVELS = np.linspace(0.0, 1.0, 21)
#: Samples of a cluster behind its stored quantiles.
REFERENCE_SAMPLES = 400


def density_quantiles(menu, name: str, rng: np.random.Generator,
                      n: int = REFERENCE_SAMPLES) -> list[float]:
    """The log-density quantiles of a cluster's own samples.

    Parameters
    ----------
    menu : graspplan.menu.GraspMenu
        The menu of the model (one object).
    name : str
        The cluster.
    rng : numpy.random.Generator
    n : int
        Samples drawn from the cluster.

    Returns
    -------
    list of float, length len(QUANTILE_LEVELS)
        The menu's log-density at the :data:`QUANTILE_LEVELS` quantiles, increasing.
    """
    poses, _ = menu.sample(n, rng, clusters=[name])
    ld = menu.log_density(poses)
    return [float(x) for x in np.quantile(ld, QUANTILE_LEVELS)]


def density_quantile(log_density: NDArray, quantiles) -> NDArray:
    """The quantiles (n,) in [0, 1] of log-densities (n,) among a cluster's samples,
    interpolated in its stored ``quantiles`` (increasing, at :data:`QUANTILE_LEVELS`).
    """
    q = np.asarray(quantiles, dtype=float)
    levels = np.linspace(0.0, 1.0, len(q))
    return np.interp(np.asarray(log_density, dtype=float), q, levels, left=0.0, right=1.0)


def executable_clusters(exp: dict, names: list[str]) -> list[str]:
    """The clusters of ``names`` that ``select`` offers by default.

    The *recommended* ones (executable, and firm at least ``MIN_FIRM`` of the time is
    plausible), else the executable ones; a cluster the experience does not mention counts as
    both. When no cluster is executable the list is empty: ``select`` then offers nothing
    (the experience entries' ``reason`` says why), unless ``--cluster`` asks.

    Parameters
    ----------
    exp : dict
        The model's ``experience`` section.
    names : list of str
        The model's clusters.

    Returns
    -------
    list of str
    """
    cl = exp.get("clusters", {})
    exe = [n for n in names if cl.get(n, {}).get("executable", True)]
    rec = [n for n in exe if cl.get(n, {}).get("recommended", True)]
    return rec or exe


def _quantiles(cl: dict, cands: list, log_density: NDArray) -> NDArray:
    """Each candidate's density quantile in its cluster (n,): the stored quantiles, else its
    rank among this call's candidates of the same cluster (an older experience section).
    """
    ld = np.asarray(log_density, dtype=float)
    out = np.empty(len(cands))
    clusters = [c.cluster for c in cands]
    for name in set(clusters):
        idx = np.array([i for i, c in enumerate(clusters) if c == name])
        ref = cl.get(name, {}).get("log_density_quantiles")
        if ref:
            out[idx] = density_quantile(ld[idx], ref)
        else:
            ranks = np.argsort(np.argsort(ld[idx], kind="stable"), kind="stable")
            out[idx] = (ranks + 1) / len(idx)
    return out


def rank_by_experience(candidates: list, exp: dict, log_density: NDArray, *,
                       shortfall: float = FIRM_SHORTFALL) -> tuple[list, list[dict]]:
    """Candidates ranked by the probability of a firm hold times the density's quantile.

    Parameters
    ----------
    candidates : list of graspplan.selector.Candidate
    exp : dict
        The model's ``experience`` section.
    log_density : ndarray of shape (n_candidates,)
        The menu's log-density of each candidate's object-frame pose.
    shortfall : float
        Candidates whose p(firm) is below (1 − ``shortfall``) × the best one's are dropped
        (1 keeps all).

    Returns
    -------
    candidates : list of graspplan.selector.Candidate
        The kept ones, best first.
    ranking : list of dict
        Per kept candidate ``{"p_firm", "density", "density_quantile", "rank_score"}``.
    """
    if not candidates:
        return [], []
    cl = exp.get("clusters", {})
    q = _quantiles(cl, candidates, log_density)
    rows = []
    for c, ld, qi in zip(candidates, log_density, q):
        e = cl.get(c.cluster)
        p = 0.5 if e is None else firm_probability(e, c.object_frame_pose, c.girdle_angle)
        rows.append((c, {"p_firm": p, "density": float(np.exp(ld)),
                         "density_quantile": float(qi), "rank_score": p * float(qi)}))
    best = max(r["p_firm"] for _, r in rows)
    keep = [i for i, (_, r) in enumerate(rows) if r["p_firm"] >= (1 - shortfall) * best]
    order = sorted(keep, key=lambda i: -rows[i][1]["rank_score"])
    return [rows[i][0] for i in order], [rows[i][1] for i in order]
