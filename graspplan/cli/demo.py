"""``graspplan demo``: the main job end to end with defaults (see :mod:`graspplan.demo`)."""

from __future__ import annotations

from graspplan.cli import add_json_flag, check_output_path, emit, seed_int
from graspplan.cli.select import add_scene_arguments, scene_from_args


def register(sub) -> None:
    """Add the ``demo`` command to the ``graspplan`` subparsers."""
    p = sub.add_parser(
        "demo", help="the main job: the Panda grasps a hammer's handle (meshcat)",
        description="Load models/hammer.json, stand the Panda on a table with the hammer "
                    "in front of it, select the best feasible (reachable, collision-free) handle "
                    "grasp, check the motion against the scene, plan it (ruckig) and execute "
                    "it (QP controller), write an animated static page and serve the live viewer "
                    "on 127.0.0.1 until interrupted.")
    p.add_argument("--model", default=None, help="model file (default: models/hammer.json)")
    p.add_argument("--html", default="demo.html", help="static page to write (default "
                                                       "%(default)s)")
    p.add_argument("--no-serve", action="store_true", help="do not serve the live viewer")
    p.add_argument("--seed", type=seed_int, default=0, help="random seed, 0 … 2**63-1")
    add_scene_arguments(p)  # default: the demo's own table (z = 0) and block
    add_json_flag(p)
    p.set_defaults(func=run)


def _verified_line(v: dict) -> str:
    """The report's physics line (graspplan.sim's trial of the chosen grasp)."""
    if v["firm"]:
        return f"  verified   : holds firmly in physics (slip {v['slip_mm']:.1f} mm)"
    if v["holds"]:
        return (f"  verified   : holds in physics, not firmly (slip {v['slip_mm']:.1f} mm, "
                f"turn {v['rotation_deg']:.1f} deg)")
    return f"  verified   : does NOT hold in physics ({v['lost_phase']}: {v['reason']})"


def run(args) -> int:
    """Run ``graspplan demo`` on parsed arguments; returns the exit code."""
    from graspplan.demo import run_demo, write_html

    html_path = check_output_path(args.html, what="--html")
    serve = not args.no_serve
    scene = None
    if args.scene is not None or args.table is not None or args.floor is not None:
        from graspplan.demo import demo_scene

        scene = scene_from_args(args)  # validated; --table overrides the file's table
        if args.scene is None:  # the demo's block stays, on a table at the height given
            scene = demo_scene().with_table(scene.table)
    res = run_demo(model_path=args.model, seed=args.seed, keep_scene=serve, scene=scene)
    rep = res.report
    if res.html is not None:
        write_html(html_path, res.html)
        rep["html"] = str(html_path)
    if serve and res.scene is not None:
        rep["url"] = res.scene.url
    if rep.get("score") is None:
        emit(args, rep, f"no reachable {rep['cluster']} grasp: {rep.get('reason')}")
        return 1
    v = rep.get("verified") or {}
    which = ("best" if v.get("rank", 1) == 1 else
             f"no. {v['rank']} (the best-ranked that holds in physics) of")
    text = "\n".join([
        f"graspplan demo: {rep['robot']} grasps the {rep['object']}'s {rep['cluster']}",
        f"  selected   : {which} {rep['candidates']} feasible / {rep['sampled']} sampled "
        f"grasps in {rep['select_s']:.2f} s, score {rep['score']:+.3f} "
        f"(turned {rep['girdle_angle_deg']:.0f} deg about the handle)"
        if rep.get("girdle_angle_deg") is not None else
        f"  selected   : {which} {rep['candidates']} feasible grasps, score "
        f"{rep['score']:+.3f}",
        f"  checked    : certified collision-free at the table (clearance "
        f"{rep['clearance_mm']:.1f} mm, finger penetration {rep['penetration_mm']:.2f} mm)"
        if rep.get("clearance_mm") is not None else "  checked    : certified collision-free",
        (f"  planned    : around the {', '.join(rep['obstacles'])} with {rep['planner']} in "
         f"{rep['planning_time_s'] * 1e3:.0f} ms; smallest clearance along the motion "
         f"{rep['min_clearance_mm']:.1f} mm") if rep.get("planner") else
        f"  motion     : straight (collision-free); smallest clearance "
        f"{rep.get('min_clearance_mm', float('nan')):.1f} mm",
        f"  reach      : {'converged' if rep['converged'] else 'NOT converged: ' + rep['reason']}"
        f", final error {rep['position_error_mm']:.2f} mm / {rep['orientation_error_deg']:.2f} "
        f"deg, duration {rep['duration_s']:.2f} s ({rep['ticks']} ticks at 500 Hz, median tick "
        f"{rep['tick_median_us']:.0f} us)",
    ] + ([_verified_line(rep["verified"])] if rep.get("verified") else []) + [
        f"  page       : {html_path} (static, animated; works offline)",
        f"  total      : {rep['elapsed_s']:.1f} s",
    ] + ([f"  live viewer: {res.scene.url}  (Ctrl-C to stop)"] if serve else []))
    emit(args, rep, text)
    if serve and res.scene is not None:
        res.scene.serve_until_interrupted()
    return 0 if rep["converged"] else 1
