"""Physics verification: calibration against ACRONYM's FleX labels, cost, and the shipped models.

1. **Calibration** (the ACRONYM Mug, CC BY-NC 4.0, not in this repository: ``--h5 FILE``, else
   ``$GRASPPLAN_ACRONYM`` or ``../shared``; exits 2 when missing). The object is the Mug's mesh
   (convex decomposition, cached) with ACRONYM's own mass and friction (``object/mass``,
   ``object/friction``); the centre of mass is the uniform-density default (it lands within
   1 mm of ACRONYM's ``object/com``). Two **disjoint balanced** samples of the 2000 grasps
   (``--per-class`` successes and as many failures each, seeded): the *tuning* split and the
   *held-out* split. The verdict's one calibrated rule, "the contact's centre of pressure at
   least ``pad_margin`` inside each pad", is tuned on the tuning split (the margin maximising
   balanced accuracy over a grid); the held-out split reports balanced accuracy, TPR and TNR
   of that margin, and of the raw "still between both fingers" for comparison. The target is
   a held-out balanced accuracy >= 0.85.
2. **Cost**: milliseconds per grasp of the whole protocol on one core (in this process).
3. **Shipped models** (``models/*.json``, Panda, default physical properties: uniform density
   500 kg/m³, friction ``--friction``): the ``--top`` grasps ``select`` returns at each of
   ``--placements`` random table placements (upright, random heading), verified; then
   ``refine``'s trials at *other* placements, and the same selection ranked by experience
   (p(firm) × the density's quantile in its cluster, candidates far below the best p(firm)
   dropped, clusters a parallel jaw cannot execute skipped: :mod:`graspplan.sim.ranking`),
   verified again; "overall" pools the four models. Hold and firm
   rates per cluster, before and after, and the most common reasons.

Run: ``.venv/bin/python benchmarks/physics.py [--workers N] [--json]``.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from pathlib import Path

import numpy as np


def balanced_accuracy(pred, truth) -> tuple[float, float, float]:
    """(balanced accuracy, TPR, TNR) of boolean predictions (n,) against labels (n,)."""
    pred, truth = np.asarray(pred, bool), np.asarray(truth, bool)
    tpr = float(np.mean(pred[truth])) if truth.any() else float("nan")
    tnr = float(np.mean(~pred[~truth])) if (~truth).any() else float("nan")
    return (tpr + tnr) / 2, tpr, tnr


def features(results):
    """Per trial: in hand (n,), smallest pad inside margin [m] (n,) (−inf when no contact)."""
    in_hand = np.array([r.in_hand for r in results])
    inside = np.array([min(r.pad_inside) if np.all(np.isfinite(r.pad_inside)) else -np.inf
                       for r in results])
    return in_hand, inside


def tune_margin(in_hand, inside, truth, grid):
    """The pad margin [m] of ``grid`` maximising balanced accuracy (ties: the smallest)."""
    scores = [balanced_accuracy(in_hand & (inside >= m), truth)[0] for m in grid]
    k = int(np.argmax(scores))
    return float(grid[k]), float(scores[k])


def run(executor, robot, obj, poses, protocol, **kw):
    from graspplan.sim.verify import verify_grasps

    return verify_grasps(robot, obj, poses, protocol=protocol, executor=executor, **kw)


def calibration(args, ex) -> dict | None:
    import h5py

    from graspplan.learn.acronym import SAMPLE_HINT, find_mesh, find_sample, read_acronym
    from graspplan.sim import Physical, Protocol, object_from_mesh

    h5 = args.h5 or find_sample()
    if h5 is None:
        print(f"benchmarks/physics.py: the ACRONYM sample is missing: {SAMPLE_HINT}",
              file=sys.stderr)
        return None
    g = read_acronym(h5)
    mesh = find_mesh(g)
    if mesh is None:
        print(f"benchmarks/physics.py: the mesh of {h5} is missing", file=sys.stderr)
        return None
    with h5py.File(h5, "r") as f:
        mass = float(f["object/mass"][()])
        friction = float(f["object/friction"][()])
        com_acronym = np.asarray(f["object/com"][()], float)
    t0 = time.perf_counter()
    obj = object_from_mesh(mesh, g.scale, Physical(mass=mass, friction=friction))
    t_mesh = time.perf_counter() - t0
    rng = np.random.default_rng(args.seed)
    pos = rng.permutation(np.flatnonzero(g.success))
    neg = rng.permutation(np.flatnonzero(~g.success))
    k = args.per_class
    if 2 * k > min(len(pos), len(neg)):
        raise SystemExit(f"--per-class {k}: only {len(pos)} successes and {len(neg)} failures")
    tune = np.concatenate([pos[:k], neg[:k]])
    held = np.concatenate([pos[k:2 * k], neg[k:2 * k]])
    proto = Protocol(pad_margin=-np.inf)  # the raw figures; the rule is applied here
    t0 = time.perf_counter()
    res_t = run(ex, "panda", obj, g.poses[tune], proto)
    res_h = run(ex, "panda", obj, g.poses[held], proto)
    wall = time.perf_counter() - t0
    if args.output:
        raw = {"tune": [[int(i), bool(g.success[i]), r.in_hand, min(r.pad_inside), r.slip,
                         r.rotation] for i, r in zip(tune, res_t)],
               "held": [[int(i), bool(g.success[i]), r.in_hand, min(r.pad_inside), r.slip,
                         r.rotation] for i, r in zip(held, res_h)]}
        Path(args.output + ".trials.json").write_text(json.dumps(raw, default=float) + "\n")
    grid = np.round(np.arange(-2.0, 6.01, 0.25), 2) * 1e-3
    ih_t, in_t = features(res_t)
    margin, ba_tune = tune_margin(ih_t, in_t, g.success[tune], grid)
    ih_h, in_h = features(res_h)
    truth_h = g.success[held]
    ba, tpr, tnr = balanced_accuracy(ih_h & (in_h >= margin), truth_h)
    ba_raw, tpr_raw, tnr_raw = balanced_accuracy(ih_h, truth_h)
    ba1, tpr1, tnr1 = balanced_accuracy(ih_h & (in_h >= 1e-3), truth_h)
    # cost on one core: the whole protocol, in this process
    n_cost = min(args.cost_grasps, len(held))
    from graspplan.sim.hand import hand_model
    from graspplan.sim.protocol import run_trial
    from graspplan.sim.world import build_world

    w = build_world(hand_model("panda"), obj)
    t0 = time.perf_counter()
    steps = 0
    for i in held[:n_cost]:
        steps += run_trial(w, g.poses[i], protocol=proto).steps
    cost = time.perf_counter() - t0
    return {"object": Path(g.object_file).stem or g.source,
            "grasps": {"tuning": int(len(tune)), "held_out": int(len(held))},
            "mass_kg": mass, "friction": friction,
            "com_offset_from_acronym_mm": float(1000 * np.linalg.norm(obj.com - com_acronym)),
            "convex_parts": len(obj.parts), "decomposition_s": round(t_mesh, 2),
            "pad_margin_mm": round(1000 * margin, 3),
            "tuning_balanced_accuracy": round(ba_tune, 4),
            "held_out": {"balanced_accuracy": round(ba, 4), "tpr": round(tpr, 4),
                         "tnr": round(tnr, 4)},
            "held_out_in_hand_only": {"balanced_accuracy": round(ba_raw, 4),
                                      "tpr": round(tpr_raw, 4), "tnr": round(tnr_raw, 4)},
            "held_out_margin_1mm": {"balanced_accuracy": round(ba1, 4), "tpr": round(tpr1, 4),
                                    "tnr": round(tnr1, 4)},
            "ms_per_grasp_one_core": round(1000 * cost / n_cost, 1),
            "steps_per_s": round(steps / cost),
            "wall_s_all_trials": round(wall, 1)}


def _select_top(sel, menu, pose, k, rng, exp=None, n_candidates=32):
    """The ``k`` best candidates ``select`` returns at ``pose`` (experience-ranked when given)
    and their predicted p(firm) (None before refine).
    """
    from graspplan.sim.trials import executable_clusters, rank_by_experience

    clusters = None if exp is None else executable_clusters(exp, menu.cluster_names())
    res = sel.select(pose, clusters=clusters, n_candidates=n_candidates, rng=rng, clearance=0)
    cands = res.candidates
    p_firm: list = [None] * len(cands)
    if exp is not None and cands:
        ld = menu.log_density(np.array([c.object_frame_pose for c in cands]))
        cands, ranks = rank_by_experience(cands, exp, ld)
        p_firm = [r["p_firm"] for r in ranks]
    return cands[:k], p_firm[:k]


def _rates(pairs) -> dict:
    rows: dict = {}
    preds: dict = {}
    for cluster, r, p in pairs:
        rows.setdefault(cluster, []).append(r)
        preds.setdefault(cluster, []).append(p)
    out = {}
    for c, rs in sorted(rows.items()):
        ps = [p for p in preds[c] if p is not None]
        reasons = collections.Counter(_reason_key(r.reason) for r in rs if not r.firm)
        out[c] = {"n": len(rs), "in_hand": round(float(np.mean([r.in_hand for r in rs])), 3),
                  "firm_in_hand": round(float(np.mean([_firm_in_hand(r) for r in rs])), 3),
                  "hold": round(float(np.mean([r.holds for r in rs])), 3),
                  "firm": round(float(np.mean([r.firm for r in rs])), 3),
                  "median_slip_mm": _median((r.slip for r in rs if r.holds), 1000),
                  "median_rotation_deg": _median((r.rotation for r in rs if r.holds),
                                                 180 / np.pi),
                  "reasons": dict(reasons.most_common(3)),
                  "mean_p_firm": round(float(np.mean(ps)), 3) if ps else None}
    return out


def shipped(args, ex) -> dict:
    """Per shipped model: the grasps ``select`` returns at random table placements, verified
    before and after ``refine`` (trials at other placements), per cluster.
    """
    from graspplan.menu import GraspMenu
    from graspplan.model import load_model, shipped_models
    from graspplan.robot import load_robot
    from graspplan.scene import Scene
    from graspplan.selector import GraspSelector
    from graspplan.sim import Physical, object_from_geometry
    from graspplan.sim.hand import hand_model
    from graspplan.sim.trials import experience, run_cluster_trials, table_placements
    from graspplan.sim.verify import verify_grasps

    robot = load_robot("panda")
    hand = hand_model(robot)
    out = {}
    for name, path in shipped_models().items():
        model = load_model(path)
        geo = model.extra.get("geometry")
        if not geo:
            continue
        menu = GraspMenu([model])
        sel = GraspSelector(menu, robot, scene=Scene().with_table(0.0))
        obj = object_from_geometry(geo, Physical(friction=args.friction), source=str(path))
        rng = np.random.default_rng([args.seed, 1])
        test_poses = table_placements(obj, rng, args.placements, 0.0)
        # refine: trials at other placements
        t_rng = np.random.default_rng([args.seed, 2])
        train_poses = table_placements(obj, t_rng, args.refine_placements, 0.0)
        per = max(1, -(-args.refine_trials // args.refine_placements))
        trials, rejected = run_cluster_trials(sel, obj, str(robot.source), model.names,
                                              train_poses, per, t_rng, executor=ex)
        exp = experience(model, trials, rejected, robot="panda", hand_width=hand.open_width,
                         friction=obj.friction, seed=args.seed, com=obj.com, rng=t_rng,
                         menu=menu, pad_half=hand.jaws[0].pad_half)
        report = {}
        for label, e in (("before", None), ("after", exp)):
            s_rng = np.random.default_rng([args.seed, 3])
            pairs = []
            for pose in test_poses:
                cands, p_firm = _select_top(sel, menu, pose, args.top, s_rng, e,
                                            args.candidates if e is None
                                            else args.after_candidates)
                if not cands:
                    continue
                res = verify_grasps(str(robot.source), obj,
                                    np.array([c.object_frame_pose for c in cands]), pose,
                                    executor=ex)
                pairs += [(c.cluster, r, p) for c, r, p in zip(cands, res, p_firm)]
            allr = [r for _, r, _ in pairs]
            report[label] = {"grasps": len(allr), "firm_count": int(sum(r.firm for r in allr)),
                             "firm_in_hand": round(float(np.mean([_firm_in_hand(r)
                                                                  for r in allr])), 3)
                             if allr else None,
                             "in_hand": round(float(np.mean([r.in_hand for r in allr])), 3)
                             if allr else None,
                             "hold": round(float(np.mean([r.holds for r in allr])), 3)
                             if allr else None,
                             "firm": round(float(np.mean([r.firm for r in allr])), 3)
                             if allr else None,
                             "clusters": _rates(pairs)}
        report["skipped_after_refine"] = {n: c["reason"] for n, c in exp["clusters"].items()
                                          if not c["executable"]}
        report["refine_trials"] = {n: {"trials": c["trials"], "firm_rate": round(
            c["firm_rate"], 3), "width_mm": c.get("width_mm")} for n, c in exp["clusters"].items()}
        out[name] = {"mass_kg": round(obj.mass, 4), "com": [round(float(x), 4) for x in obj.com],
                     **report}
    return out


def _overall(models: dict) -> dict:
    """Before and after refine: the grasps returned and the share firm, all models pooled."""
    out = {}
    for label in ("before", "after"):
        n = sum(m[label]["grasps"] for m in models.values())
        firm = sum(m[label]["firm_count"] for m in models.values())
        out[label] = {"grasps": n, "firm": firm, "firm_rate": round(firm / n, 3) if n else None}
    return out


def _firm_in_hand(r) -> bool:
    """Firm without the pad rule (the issue's probe): in hand, moved <= 10 mm and 15°."""
    return bool(r.in_hand and r.slip <= 0.010 and r.rotation <= np.radians(15.0))


def _median(vals, scale: float) -> float | None:
    v = [x for x in vals if np.isfinite(x)]
    return round(scale * float(np.median(v)), 2) if v else None


def _reason_key(reason: str | None) -> str:
    if reason is None:
        return "moved in the hand (not firm)"
    for key in ("in collision", "edge", "closed on nothing", "neither jaw", "fell", "lost jaw"):
        if key in reason:
            return key
    return reason[:40]


def main(argv=None) -> int:
    from graspplan.parallel import make_executor

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--h5", default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--per-class", type=int, default=200,
                   help="successes (and failures) per split (default 200: 400 a split)")
    p.add_argument("--placements", type=int, default=10,
                   help="test placements per shipped model (default 10)")
    p.add_argument("--top", type=int, default=3, help="grasps select returns per placement")
    p.add_argument("--candidates", type=int, default=32,
                   help="select's --candidates before refine (default 32)")
    p.add_argument("--after-candidates", type=int, default=32,
                   help="select's --candidates after refine (default 32)")
    p.add_argument("--refine-placements", type=int, default=6)
    p.add_argument("--refine-trials", type=int, default=96, help="refine trials per cluster")
    p.add_argument("--friction", type=float, default=0.5)
    p.add_argument("--cost-grasps", type=int, default=60)
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--skip-models", action="store_true")
    p.add_argument("--skip-calibration", action="store_true")
    p.add_argument("--json", action="store_true")
    p.add_argument("-o", "--output", default=None, help="also write the JSON report here")
    args = p.parse_args(argv)
    report: dict = {}
    with make_executor("process", args.workers) as ex:
        if not args.skip_calibration:
            cal = calibration(args, ex)
            if cal is None:
                return 2
            report["calibration"] = cal
        if not args.skip_models:
            report["shipped_models"] = shipped(args, ex)
    if "shipped_models" in report:
        report["overall"] = _overall(report["shipped_models"])
    text = json.dumps(report, indent=1)
    if args.output:
        Path(args.output).write_text(text + "\n")
    if args.json:
        print(text)
        return 0
    c = report.get("calibration")
    if c is None:
        c = {"object": "-", "grasps": {"tuning": 0, "held_out": 0}, "pad_margin_mm": None,
             "tuning_balanced_accuracy": None, "ms_per_grasp_one_core": None,
             "steps_per_s": None, "held_out": {"balanced_accuracy": None, "tpr": None,
                                                "tnr": None},
             "held_out_in_hand_only": {"balanced_accuracy": None},
             "held_out_margin_1mm": {"balanced_accuracy": None}}
    h = c["held_out"]
    print(f"ACRONYM {c['object']}: pad margin tuned on {c['grasps']['tuning']} grasps: "
          f"{c['pad_margin_mm']} mm (balanced accuracy {c['tuning_balanced_accuracy']})")
    print(f"  held-out ({c['grasps']['held_out']}): balanced accuracy {h['balanced_accuracy']} "
          f"(TPR {h['tpr']}, TNR {h['tnr']}); still between the fingers only: "
          f"{c['held_out_in_hand_only']['balanced_accuracy']}; margin 1 mm: "
          f"{c['held_out_margin_1mm']['balanced_accuracy']}")
    print(f"  {c['ms_per_grasp_one_core']} ms per grasp on one core ({c['steps_per_s']} steps/s)")
    for name, m in report.get("shipped_models", {}).items():
        print(f"{name} (mass {m['mass_kg']} kg, Panda, friction {args.friction}):")
        for label in ("before", "after"):
            r = m[label]
            print(f"  {label:6s} refine: {r['grasps']} grasps, in hand {r['in_hand']}, hold "
                  f"{r['hold']}, firm {r['firm']} (without the pad rule: {r['firm_in_hand']})")
            for cl, x in r["clusters"].items():
                print(f"    {cl:10s} n {x['n']:3d}  in hand {x['in_hand']:.2f}  hold "
                      f"{x['hold']:.2f}  firm {x['firm']:.2f} ({x['firm_in_hand']:.2f})  "
                      f"slip {x['median_slip_mm']} mm  rot {x['median_rotation_deg']} deg  "
                      f"{x['reasons']}" + ("" if x["mean_p_firm"] is None else
                                           f"  predicted p(firm) {x['mean_p_firm']:.2f}"))
        if m["skipped_after_refine"]:
            print(f"  skipped after refine: {m['skipped_after_refine']}")
        if not m["after"]["grasps"]:
            print("  after refine select returns no grasp: every cluster is skipped")
    for label, o in report.get("overall", {}).items():
        print(f"overall {label} refine: {o['firm']} of {o['grasps']} grasps firm "
              f"({o['firm_rate']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
