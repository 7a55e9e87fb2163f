"""graspplan.engine: the one select-then-reach flow, its request checks and its constants.

The command line, the demo and the service must give the same selection and the same reach as a
direct engine call for the same seed (their JSON compared); bad offsets and poses raise an
InputError naming the value; neither the engine nor the service's schemas import the command
line; the 0.10 m default pre-grasp offset is written once.
"""

from __future__ import annotations

import ast
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from graspplan import engine
from graspplan.errors import GraspPlanError, InputError
from tests.cli_helpers import run_cli

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "graspplan"
CLUSTER = "handle"
CANDIDATES = 16
SEED = 3


# ------------------------------------------------------------------------------- the flow
@pytest.fixture(scope="module")
def demo_setup():
    from graspplan.demo import HAMMER_POSE, default_model_path, demo_scene
    from graspplan.menu import GraspMenu
    from graspplan.robot import load_robot

    menu = GraspMenu.load(default_model_path())
    return menu, load_robot("panda"), demo_scene(), np.asarray(HAMMER_POSE, float)


def _selector(demo_setup):
    menu, robot, scene, _ = demo_setup
    return engine.make_selector(menu, robot, scene=scene)


@pytest.fixture(scope="module")
def reached(demo_setup):
    """The engine's select-then-reach on the Panda in the demo's scene (table and block)."""
    pose = demo_setup[3]
    return engine.select_and_reach(_selector(demo_setup), pose, model="hammer.json",
                                   clusters=CLUSTER, n_candidates=CANDIDATES, seed=SEED)


def test_the_engine_selects_and_reaches_the_best_grasp_in_the_demo_scene(reached, demo_setup):
    robot, pose = demo_setup[1], demo_setup[3]
    best = reached.candidate
    assert best is not None and best.cluster == CLUSTER
    assert reached.converged and reached.report.collision_free, reached.report.reason
    np.testing.assert_array_equal(reached.target, best.grasp_pose)
    # it drove along the candidate's own configurations, and the hand is at the grasp
    assert reached.report.given_configurations
    assert np.linalg.norm(robot.fk(reached.report.q_final)[:3] - best.grasp_pose[:3]) < 1e-3
    d = reached.to_dict()
    json.dumps(d)  # JSON-safe
    assert d["source"] == "model" and d["model"] == "hammer.json" and d["object"] == "hammer"
    assert d["selected"] == best.to_dict()
    assert d["object_pose"] == [float(x) for x in pose]
    assert d["converged"] is True and d["robot"] == "panda"
    # the best is the selection's best: the same seed selects the same ranking again
    again = engine.select_grasps(_selector(demo_setup), pose, clusters=CLUSTER,
                                 n_candidates=CANDIDATES, seed=SEED, clearance=1)
    assert again.best.to_dict() == best.to_dict()
    assert d["candidates"] == len(again.selection.candidates)


def test_a_reach_to_a_bare_target_reports_its_source(demo_setup, reached):
    from graspplan.robot.collision import CollisionChecker

    robot, scene = demo_setup[1], demo_setup[2]
    res = engine.reach_target(robot, reached.target, checker=CollisionChecker(robot, scene),
                              seed=SEED)
    assert res.source == {"source": "target"} and res.candidate is None
    assert res.converged, res.report.reason
    assert res.to_dict()["target"] == [float(x) for x in reached.target]


def test_nothing_feasible_raises_naming_the_reasons(demo_setup):
    menu, robot, scene, _ = demo_setup
    far = np.array([5.0, 0, 0.015, 1, 0, 0, 0])  # 5 m away: out of the Panda's reach
    choice = engine.select_grasps(engine.make_selector(menu, robot, scene=scene), far,
                                  clusters=CLUSTER, n_candidates=4, seed=0)
    assert choice.best is None
    with pytest.raises(GraspPlanError, match=r"no feasible grasp of hammer for the object at "
                                             r"\[5\.0, .*handle: "):
        engine.reach_grasp(choice)


def _same_reach(a: dict, b: dict) -> None:
    """Two reach JSON objects agree on everything but the measured times."""
    timed = ("tick_time_median_us", "tick_time_p99_us", "planning_time", "elapsed_s",
             "timing_s", "certify_time", "times")
    keys = set(a) - {k for k in a if any(t in k for t in timed)}
    assert keys <= set(b)
    for k in sorted(keys):
        if k == "selected":
            assert a[k] == b[k]
        else:
            assert _no_times(a[k]) == _no_times(b[k]), k


def _no_times(v):
    if isinstance(v, dict):
        return {k: _no_times(x) for k, x in v.items() if "time" not in k and k != "elapsed_s"}
    return v


def _scene_file(tmp_path: Path, demo_setup) -> Path:
    from graspplan.demo import BLOCK, TABLE_HEIGHT

    p = tmp_path / "demo_scene.toml"
    p.write_text(f"table = {TABLE_HEIGHT}\n\n[[box]]\nname = \"{BLOCK['name']}\"\n"
                 f"size = {BLOCK['size']}\npose = {BLOCK['pose']}\n")
    return p


def _pose_text(pose) -> str:
    return " ".join(repr(float(x)) for x in pose)


def test_the_command_line_reaches_what_the_engine_reaches(reached, demo_setup, tmp_path,
                                                           capsys):
    from graspplan.demo import default_model_path

    rc, out, err = run_cli(["reach", "--robot", "panda", "--model", default_model_path(),
                            "--object-pose", _pose_text(demo_setup[3]),
                            "--scene", _scene_file(tmp_path, demo_setup),
                            "--cluster", CLUSTER, "--candidates", CANDIDATES,
                            "--seed", SEED, "--json"], capsys)
    assert rc == 0, err
    cli = json.loads(out)
    direct = reached.to_dict()
    assert cli["model"] == str(default_model_path())
    direct["model"] = cli["model"]  # the command line names the model by its argument
    _same_reach(direct, cli)


def test_the_command_line_selects_what_the_engine_selects(demo_setup, tmp_path, capsys):
    from graspplan.demo import default_model_path

    rc, out, err = run_cli(["select", default_model_path(), "--robot", "panda",
                            "--object-pose", _pose_text(demo_setup[3]),
                            "--scene", _scene_file(tmp_path, demo_setup),
                            "--cluster", CLUSTER, "--candidates", CANDIDATES,
                            "--seed", SEED, "-n", 3, "--json"], capsys)
    assert rc == 0, err
    cli = json.loads(out)
    choice = engine.select_grasps(_selector(demo_setup), demo_setup[3],
                                  model=str(default_model_path()), clusters=[CLUSTER],
                                  n_candidates=CANDIDATES, seed=SEED, clearance=3)
    direct = choice.to_dict(top=3)
    assert len(direct["candidates"]) == 3
    for k in ("model", "object", "robot", "object_pose", "base", "candidates", "sampled",
              "reachable", "unreachable", "rejected"):
        assert cli[k] == direct[k], k
    assert cli["scene"]["table"] == direct["scene"]["table"] == 0.0


def test_the_service_reaches_and_selects_what_the_engine_does(reached, demo_setup):
    from graspplan.demo import default_model_path
    from graspplan.serve.engine import Engine

    menu, _, scene, pose = demo_setup
    eng = Engine(menu, ["panda"])
    ctx = {"scene": scene, "version": 7}
    req = {"object": "hammer", "object_pose": [float(x) for x in pose], "clusters": CLUSTER,
           "candidates": CANDIDATES, "seed": SEED}
    served = eng.reach(req, ctx)
    assert served["scene_version"] == 7
    direct = reached.to_dict()
    assert served["model"] == Path(default_model_path()).name == "hammer.json"
    _same_reach(direct, served)
    sel = eng.select({**req, "n": 3}, ctx)
    choice = engine.select_grasps(_selector(demo_setup), pose, clusters=CLUSTER,
                                  n_candidates=CANDIDATES, seed=SEED, clearance=3)
    assert sel["candidates"] == choice.to_dict(top=3)["candidates"]


def test_the_demo_reaches_what_the_engine_reaches(demo_setup):
    from graspplan.demo import run_demo

    rep = run_demo(build_scene=False, seed=SEED, cluster=CLUSTER, candidates=CANDIDATES).report
    assert rep["converged"], rep
    choice = engine.select_grasps(_selector(demo_setup), demo_setup[3], clusters=CLUSTER,
                                  n_candidates=CANDIDATES, seed=SEED, clearance=5)
    rank = (rep.get("verified") or {}).get("rank", 1)  # with MuJoCo: the first that holds
    cand = choice.selection.candidates[rank - 1]
    assert rep["grasp_pose"] == [float(x) for x in cand.grasp_pose]
    assert rep["q_goal"] == [float(x) for x in cand.q_goal]
    assert rep["score"] == float(cand.score)
    assert rep["candidates"] == len(choice.selection.candidates)
    direct = engine.reach_grasp(choice, cand, rate=500.0, seed=SEED, record_every=10).report
    assert rep["ticks"] == direct.ticks
    assert rep["position_error_mm"] == float(direct.position_error * 1e3)
    assert rep["duration_s"] == float(direct.duration)
    assert rep["min_clearance_mm"] == float(direct.min_clearance * 1e3)


# --------------------------------------------------------------------------- the checks
@pytest.mark.parametrize("value", [-0.01, 1.5, math.nan, math.inf, "far", None])
def test_a_bad_offset_is_an_input_error_naming_it(value):
    with pytest.raises(InputError) as e:
        engine.check_pregrasp_offset(value, what="--pregrasp-offset")
    msg = str(e.value)
    assert msg.startswith("--pregrasp-offset") and (str(value) in msg or repr(value) in msg)


@pytest.mark.parametrize("value", [0.0, 0.05, engine.MAX_PREGRASP_OFFSET, 1])
def test_a_good_offset_passes(value):
    assert engine.check_pregrasp_offset(value) == float(value)


@pytest.mark.parametrize("value, fragment", [
    ("0.5 0 0.1 1 0 0", "7"),
    ("0.5 0 x 1 0 0 0", "x"),
    ([0.5, 0, 0.1, 0, 0, 0, 0], "quaternion"),
    ([0.5, 0, math.nan, 1, 0, 0, 0], "nan"),
    ([0.5, 0, 0.1, 1, 0, 0], "7"),
    ({"x": 1}, "7 numbers"),
    ([0.5, 0, True, 1, 0, 0, 0], "7 numbers"),
])
def test_a_bad_pose_is_an_input_error_naming_it(value, fragment):
    with pytest.raises(InputError) as e:
        engine.check_pose(value, what="object_pose")
    msg = str(e.value)
    assert msg.startswith("object_pose") and fragment in msg, msg


def test_a_pose_string_and_a_list_are_the_same_pose():
    q = [0.5, 0, 0.1, 0.9999, 0.01, 0, 0]  # unit within 1e-3: renormalised
    a = engine.check_pose(", ".join(map(str, q)), what="p")
    b = engine.check_pose(q, what="p")
    np.testing.assert_array_equal(a, b)
    assert abs(np.linalg.norm(a[3:]) - 1) < 1e-12
    for bad in ("0.5 0 0.1 2 0 0 0", [0.5, 0, 0.1, 2, 0, 0, 0]):
        with pytest.raises(InputError, match="p: quaternion norm 2"):
            engine.check_pose(bad, what="p")


def test_the_service_and_the_command_line_refuse_the_same_offset(demo_setup, capsys):
    from graspplan.demo import default_model_path
    from graspplan.serve.engine import Engine, FieldError

    eng = Engine(demo_setup[0], ["panda"])
    with pytest.raises(FieldError) as e:
        eng.select({"object_pose": [0.45, 0, 0.015, 1, 0, 0, 0], "pregrasp_offset": 1.5})
    assert e.value.field == "pregrasp_offset" and "1.5" in str(e.value)
    rc, _, err = run_cli(["select", default_model_path(), "--robot", "panda",
                          "--object-pose", "0.45 0 0.015 1 0 0 0",
                          "--pregrasp-offset", "1.5"], capsys)
    assert rc == 2 and "--pregrasp-offset must be in [0, 1] m, got 1.5" in err
    assert str(e.value) == "pregrasp_offset must be in [0, 1] m, got 1.5"


# ---------------------------------------------------------------------------- the layers
def _imports(source: str, package: str) -> set[str]:
    """Every module a source in ``package`` imports, at any depth (inside functions too), the
    relative imports resolved.
    """
    out = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            out.add(base)
            out |= {f"{base}.{a.name}" for a in node.names}
    return out


def _cli_imports(source: str, package: str) -> list[str]:
    return sorted(m for m in _imports(source, package)
                  if m == "graspplan.cli" or m.startswith("graspplan.cli."))


@pytest.mark.parametrize("rel", ["graspplan/engine.py", "graspplan/serve/schemas.py",
                                 "graspplan/serve/engine.py", "graspplan/serve/app.py",
                                 "graspplan/serve/workers.py", "graspplan/demo.py",
                                 "graspplan/client.py"])
def test_the_engine_and_the_service_do_not_import_the_command_line(rel):
    path = ROOT / rel
    package = ".".join(path.relative_to(ROOT).parts[:-1])
    assert not _cli_imports(path.read_text(), package), rel


def test_the_import_check_sees_an_import_of_the_command_line():
    src = "import numpy\ndef f():\n    from graspplan.cli import MAX_SEED\n"
    assert _cli_imports(src, "graspplan.serve") == ["graspplan.cli", "graspplan.cli.MAX_SEED"]
    assert _cli_imports("from ..cli import emit\n", "graspplan.serve") == [
        "graspplan.cli", "graspplan.cli.emit"]
    assert _cli_imports("from . import engine\nfrom ..scene import Scene\n",
                        "graspplan.serve") == []


def test_importing_the_engine_loads_no_command_line_no_numpy_no_pinocchio():
    code = ("import sys, graspplan.engine, graspplan.client\n"
            "print('numpy' in sys.modules, 'pinocchio' in sys.modules,\n"
            "      any(m.split('.')[:2] == ['graspplan', 'cli'] for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, cwd=ROOT)
    assert out.returncode == 0 and out.stdout.split() == ["False"] * 3, out.stderr
    pytest.importorskip("pydantic")
    code = ("import sys, graspplan.serve.schemas\n"
            "print(sorted(m for m in sys.modules if m.split('.')[:2] == ['graspplan', 'cli']))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, cwd=ROOT)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stderr


# ------------------------------------------------------------------------- the constant
_OFFSET = 0.10


def _offset_literals(source: str) -> list[str]:
    """Where a source writes the pre-grasp offset's value as a literal: an argument, field,
    option or lookup about a pre-grasp offset whose default is the number 0.10.
    """
    tree = ast.parse(source)
    hits = []

    def is_offset(node) -> bool:
        return isinstance(node, ast.Constant) and type(node.value) is float \
            and node.value == _OFFSET

    def named(name) -> bool:
        return isinstance(name, str) and "pregrasp" in name.lower().replace("-", "_")

    def inside(node) -> bool:
        return any(is_offset(n) for n in ast.walk(node))

    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            a = node.args
            pos = a.posonlyargs + a.args
            pairs = list(zip(pos[len(pos) - len(a.defaults):], a.defaults))
            pairs += [(x, d) for x, d in zip(a.kwonlyargs, a.kw_defaults) if d is not None]
            hits += [f"default of {x.arg} (line {d.lineno})" for x, d in pairs
                     if named(x.arg) and is_offset(d)]
        elif isinstance(node, (ast.Assign, ast.AnnAssign)) and node.value is not None:
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names = [t.id if isinstance(t, ast.Name) else getattr(t, "attr", None)
                     for t in targets]
            if any(named(n) for n in names) and inside(node.value):
                hits += [f"{n} = … (line {node.lineno})" for n in names if named(n)]
        elif isinstance(node, ast.Call):
            strs = [x.value for x in node.args if isinstance(x, ast.Constant)]
            if any(named(s) for s in strs) and (any(is_offset(x) for x in node.args)
                                                or any(is_offset(k.value)
                                                       for k in node.keywords)):
                hits.append(f"call with {strs} (line {node.lineno})")
            hits += [f"{k.arg}= (line {node.lineno})" for k in node.keywords
                     if named(k.arg) and is_offset(k.value)]
    return hits


def test_the_literal_check_finds_each_way_of_writing_the_default():
    src = ("def f(x, pregrasp_offset: float = 0.10): pass\n"
           "def g(*, pregrasp_offset=0.10): pass\n"
           "class R:\n    pregrasp_offset: float = Field(0.10, ge=0.0)\n"
           "PREGRASP_OFFSET = 0.10\n"
           "p.add_argument('--pregrasp-offset', type=float, default=0.10)\n"
           "o = req.get('pregrasp_offset', 0.10)\n"
           "reach(robot, pregrasp_offset=0.10)\n"
           "lift_height = 0.10\ndef h(detection=0.10): pass\n")
    assert len(_offset_literals(src)) == 7


def test_the_default_offset_is_written_once_in_the_package():
    hits = {}
    for path in sorted(PKG.rglob("*.py")):
        found = _offset_literals(path.read_text())
        if found:
            hits[str(path.relative_to(ROOT))] = found
    assert hits == {"graspplan/defaults.py": ["PREGRASP_OFFSET = … (line "
                                              f"{_line_of(PKG / 'defaults.py')})"]}, hits


def _line_of(path: Path) -> int:
    for i, line in enumerate(path.read_text().splitlines(), 1):
        if line.startswith("PREGRASP_OFFSET = "):
            return i
    raise AssertionError(f"{path} defines no PREGRASP_OFFSET")


def test_every_default_is_the_engines_constant():
    import inspect

    import graspplan.cli.reachability as reach_cli
    from graspplan.cli import MAX_PREGRASP_OFFSET, MAX_SEED, build_parser
    from graspplan.client import Client
    from graspplan.robot import ik
    from graspplan.robot.reach import ReachOptions
    from graspplan.selector import GraspSelector

    assert ik.PREGRASP_OFFSET is engine.PREGRASP_OFFSET
    assert reach_cli.PREGRASP_OFFSET is engine.PREGRASP_OFFSET
    assert (MAX_PREGRASP_OFFSET, MAX_SEED) == (engine.MAX_PREGRASP_OFFSET, engine.MAX_SEED)
    assert ReachOptions().pregrasp_offset is engine.PREGRASP_OFFSET
    for f in (GraspSelector.__init__, Client.select, Client.reach,
              engine.reach_target, engine.make_selector):
        assert inspect.signature(f).parameters["pregrasp_offset"].default \
            is engine.PREGRASP_OFFSET, f
    parser = build_parser()
    for cmd in (["select", "m.json", "--robot", "panda"], ["reach", "--robot", "panda"]):
        assert parser.parse_args(cmd).pregrasp_offset is engine.PREGRASP_OFFSET
    schemas = pytest.importorskip("graspplan.serve.schemas")
    for model in (schemas.SelectRequest, schemas.ReachRequest):
        assert model.model_fields["pregrasp_offset"].default is engine.PREGRASP_OFFSET


# ------------------------------------------------------------------ the robot's experience
def _experienced_model(tmp_path, entries: dict) -> Path:
    from graspplan.demo import default_model_path

    doc = json.loads(Path(default_model_path()).read_text())
    doc["experience"] = {"robot": "panda", "friction": 0.5, "clusters": entries}
    p = tmp_path / "hammer-experienced.json"
    p.write_text(json.dumps(doc))
    return p


def test_experienced_clusters_names_why_each_skipped_cluster_is_skipped():
    exp = {"clusters": {
        "a": {"trials": 10, "firm": 9, "executable": True, "recommended": True},
        "b": {"trials": 10, "firm": 0, "executable": False,
              "reason": "wider than the stroke (87 mm > 80 mm)"},
        "c": {"trials": 10, "firm": 1, "executable": True, "recommended": False}}}
    keep, skipped = engine.experienced_clusters(exp, ["a", "b", "c", "d"])
    assert keep == ["a", "d"]  # d: no experience, offered
    assert skipped == {"b": "wider than the stroke (87 mm > 80 mm)",
                       "c": "not recommended: firm in 1 of 10 trials"}


def test_select_with_no_executable_cluster_says_why_for_each(tmp_path, capsys):
    from graspplan.menu import GraspMenu

    names = GraspMenu.load(_experienced_model(tmp_path, {})).cluster_names()
    why = {n: f"wider than the stroke ({90 + i} mm > 80 mm)" for i, n in enumerate(names)}
    model = _experienced_model(tmp_path, {n: {"trials": 0, "executable": False, "reason": r}
                                          for n, r in why.items()})
    rc, out, err = run_cli(["select", str(model), "--robot", "panda", "--object-pose",
                            "0.45 0.05 0.015 1 0 0 0", "--json"], capsys)
    assert rc == 1, err
    doc = json.loads(out)
    assert doc["candidates"] == [] and doc["skipped"] == why
    rc, out, _ = run_cli(["select", str(model), "--robot", "panda", "--object-pose",
                          "0.45 0.05 0.015 1 0 0 0"], capsys)
    assert rc == 1 and "no cluster the robot can execute" in out
    for n, r in why.items():
        assert f"{n}: {r}" in out
