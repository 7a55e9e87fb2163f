"""Issue 13: every bad input, write target, size and signal handled — exit 2, no traceback, no
hang, nothing damaged. One section per item of the issue; tests/test_fuzz.py generates inputs.

Signals are sent to child processes started here (never to anything else); every wait is
bounded. Write errors use FIFOs, sockets, folders and paths under /proc (never real devices).
"""

from __future__ import annotations

import copy
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_cli

from graspplan import _io
from graspplan.cli import json_safe
from graspplan.errors import InputError, ModelFileError

REPO = Path(__file__).resolve().parents[1]
HAMMER = REPO / "models" / "hammer.json"
PANDA = REPO / "robots" / "panda.toml"
POSE = "0.5 0 0.1 1 0 0 0"


def hammer_doc() -> dict:
    return json.loads(HAMMER.read_text())


def write_json(path: Path, doc) -> Path:
    path.write_text(json.dumps(doc))
    return path


# ============================================================================ 1. write targets
def _fifo(tmp_path, name) -> Path:
    p = tmp_path / name
    os.mkfifo(p)
    return p


def _commands(tmp_path, demos_csv, out):
    """Every command that writes, with ``out`` as its (first) output."""
    raw = tmp_path / "raw.csv"
    raw.write_text("t,wrist_x,wrist_y,wrist_z,wrist_qw,wrist_qx,wrist_qy,wrist_qz,object_x,"
                   "object_y,object_z,object_qw,object_qx,object_qy,object_qz\n"
                   "0,0,0,0,1,0,0,0,0,0,0,1,0,0,0\n")
    return {
        "learn": ["learn", demos_csv, "-o", out, "--max-clusters", 1, "--restarts", 1],
        "simulate": ["demos", "simulate", "hammer", "-o", out],
        "convert": ["demos", "convert", raw, "-o", out],
        "import-acronym": ["demos", "import-acronym", tmp_path / "no.h5", "-o", out],
        "plot": ["plot", HAMMER, "-o", out],
        "view": ["view", HAMMER, "--no-serve", "--html", out],
        "demo": ["demo", "--no-serve", "--html", out],
        "reachability": ["reachability", HAMMER, "--robot", "panda", "-o", out, "--no-plot",
                         "--grid", 1, 1, "--yaws", 1, "--samples", 1, "--executor", "serial"],
        "reachability-plot": ["reachability", HAMMER, "--robot", "panda", "--plot", out,
                              "--grid", 1, 1, "--yaws", 1, "--samples", 1,
                              "--executor", "serial"],
    }


COMMANDS = ["learn", "simulate", "convert", "import-acronym", "plot", "view", "demo",
            "reachability", "reachability-plot"]


def _name(cmd):
    return "out.png" if cmd in ("plot", "reachability-plot") else "out.json"


@pytest.mark.parametrize("cmd", COMMANDS)
def test_a_fifo_target_is_refused_and_kept(cmd, tmp_path, demos_csv, capsys):
    out = _fifo(tmp_path, _name(cmd))
    rc, _, err = run_cli(_commands(tmp_path, demos_csv, out)[cmd], capsys)
    assert rc == 2
    assert str(out) in err and "FIFO" in err
    assert out.is_fifo()  # never replaced by a regular file


@pytest.mark.parametrize("cmd", COMMANDS)
def test_a_write_error_is_exit_2_naming_the_path(cmd, tmp_path, demos_csv, capsys):
    out = Path("/proc") / _name(cmd)  # /proc takes no new files, not even from root
    rc, _, err = run_cli(_commands(tmp_path, demos_csv, out)[cmd], capsys)
    assert rc == 2
    assert str(out) in err


@pytest.mark.parametrize("cmd", ["learn", "simulate", "plot", "view", "reachability"])
def test_a_folder_as_the_output_is_exit_2(cmd, tmp_path, demos_csv, capsys):
    out = tmp_path / _name(cmd)
    out.mkdir()
    rc, _, err = run_cli(_commands(tmp_path, demos_csv, out)[cmd], capsys)
    assert rc == 2
    assert str(out) in err and "folder" in err
    assert out.is_dir() and not any(out.iterdir())


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders; the /proc "
                                              "and FIFO tests cover root")
def test_a_read_only_folder_is_exit_2(tmp_path, demos_csv, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        rc, _, err = run_cli(["learn", demos_csv, "-o", ro / "m.json"], capsys)
    finally:
        ro.chmod(0o700)
    assert rc == 2 and str(ro) in err


def test_a_socket_target_is_refused(tmp_path):
    path = tmp_path / "s.json"
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(path))
        with pytest.raises(InputError, match="socket"):
            _io.check_output_path(path)
        with pytest.raises(InputError, match="socket"):
            _io.atomic_write_text(path, "{}")
        assert path.is_socket()


def test_atomic_write_refuses_a_fifo_and_names_a_write_error(tmp_path):
    fifo = _fifo(tmp_path, "f.json")
    with pytest.raises(InputError, match="FIFO"):
        _io.atomic_write_text(fifo, "{}")
    assert fifo.is_fifo()
    with pytest.raises(InputError, match="/proc/x.json"):
        _io.atomic_write_text("/proc/x.json", "{}")
    assert not list(tmp_path.glob(".*.tmp"))


def test_several_outputs_are_written_all_or_none(tmp_path):
    a, b = tmp_path / "a.json", _fifo(tmp_path, "b.png")
    with pytest.raises(InputError, match="b.png"):
        _io.atomic_write_files({a: "{}", b: b"png"})
    assert not a.exists() and b.is_fifo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.png"]  # no temporary left
    _io.atomic_write_files({a: "{}", tmp_path / "c.png": b"png"})
    assert a.read_text() == "{}" and (tmp_path / "c.png").read_bytes() == b"png"


def test_the_same_path_twice_is_refused(tmp_path):
    with pytest.raises(InputError, match="same file"):
        _io.check_output_paths([(tmp_path / "a.json", "-o"), (tmp_path / "a.json", "--plot")])


def test_reachability_writes_no_report_when_the_plot_cannot_be_written(tmp_path, capsys):
    report = tmp_path / "r.json"
    rc, _, err = run_cli(["reachability", HAMMER, "--robot", "panda", "-o", report,
                          "--plot", "/proc/map.png", "--grid", 1, 1, "--yaws", 1,
                          "--samples", 1, "--executor", "serial"], capsys)
    assert rc == 2 and "/proc/map.png" in err
    assert not report.exists()


def test_experiment_leaves_no_folder_when_it_rejects_its_arguments(tmp_path, capsys):
    for bad in (["--duration", "-5"], ["--workers", "0"], ["--duration", "inf"]):
        out = tmp_path / "exp" / "run"
        rc, _, err = run_cli(["experiment", "-o", out, "--trials", 1, "--no-plots", *bad],
                             capsys)
        assert rc == 2, bad
        assert not (tmp_path / "exp").exists(), bad
    rc, _, err = run_cli(["experiment", "-o", "/proc/exp", "--trials", 1, "--no-plots"], capsys)
    assert rc == 2 and "/proc/exp" in err


# ============================================================================ 2. signals
def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def _descendants(pid: int) -> set[int]:
    seen, todo = set(), [pid]
    while todo:
        for c in _children(todo.pop()):
            if c not in seen:
                seen.add(c)
                todo.append(c)
    return seen


def _alive(pid: int) -> bool:
    from graspplan.parallel import process_alive

    return process_alive(pid)


def _wait_until(cond, timeout: float, step: float = 0.05) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(step)
    return cond()


def _start(args, **kw) -> subprocess.Popen:
    """``python -m graspplan ARGS``, its stdout and stderr in files (``p.out``, ``p.err``): a
    surviving child holding a pipe could not block the test."""
    import tempfile

    out = tempfile.TemporaryFile()
    err = tempfile.TemporaryFile()
    p = subprocess.Popen([sys.executable, "-m", "graspplan", *map(str, args)],
                         stdout=out, stderr=err, cwd=REPO, **kw)
    p.out, p.err = out, err
    return p


def _read(f) -> str:
    f.seek(0)
    return f.read().decode("utf-8", "replace")


def _finish(p: subprocess.Popen, timeout: float = 30) -> tuple[int, str]:
    try:
        p.wait(timeout=timeout)
    except subprocess.TimeoutExpired:  # pragma: no cover - a hang is a failure
        p.kill()
        p.wait(10)
        raise AssertionError(f"did not end in {timeout} s: {_read(p.err)[-2000:]}") from None
    return p.returncode, _read(p.err)


def _kill_all(pids):
    pids = set(pids)
    pids |= {d for c in pids for d in _descendants(c)}  # e.g. the workers of an orphaned
    for c in pids:  # forkserver; only processes this test started
        try:
            os.kill(c, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


@pytest.fixture(scope="module")
def big_demos(tmp_path_factory):
    """Demonstrations for a fit that runs for many seconds with two workers."""
    from conftest import hammer_like_mixture

    from graspplan.learn.demos import write_demonstrations

    X, _ = hammer_like_mixture().sample(1500, np.random.default_rng(3))
    path = tmp_path_factory.mktemp("sig") / "demos.csv"
    write_demonstrations(path, X)
    return path


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGKILL])
def test_learn_workers_and_forkserver_end_with_learn(sig, big_demos, tmp_path):
    p = _start(["learn", big_demos, "-o", tmp_path / "m.json", "--workers", "2", "-q"])
    kids: set[int] = set()
    try:
        # the forkserver and both workers (grandchildren) are up
        assert _wait_until(lambda: len(_descendants(p.pid)) >= 3, 60), "no workers started"
        kids = _descendants(p.pid)
        time.sleep(0.3)
        kids |= _descendants(p.pid)
        p.send_signal(sig)
        rc, err = _finish(p)
        assert "Traceback" not in err
        if sig != signal.SIGKILL:
            assert rc == 128 + sig and "terminated" in err, err
        assert _wait_until(lambda: not any(_alive(c) for c in kids), 10), \
            [c for c in kids if _alive(c)]
        assert not (tmp_path / "m.json").exists()
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(10)
        _kill_all(c for c in kids if _alive(c))


def _viewer_up(p: subprocess.Popen, timeout: float = 60) -> None:
    """Wait for the 'live viewer' line (the server is listening)."""
    if not _wait_until(lambda: "live viewer" in _read(p.out) or p.poll() is not None, timeout,
                       0.1) or p.poll() is not None:
        raise AssertionError(f"viewer did not start: {_read(p.out)!r} {_read(p.err)!r}")


@pytest.mark.parametrize("cmd", ["view", "demo"])
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGKILL])
def test_the_meshcat_server_ends_with_view_and_demo(cmd, sig, tmp_path):
    args = ["view", HAMMER] if cmd == "view" else ["demo", "--html", tmp_path / "d.html"]
    p = _start(args)
    kids: set[int] = set()
    try:
        _viewer_up(p)
        kids = _descendants(p.pid)
        assert kids, "no meshcat server"
        p.send_signal(sig)
        rc, err = _finish(p)
        assert "Traceback" not in err
        if sig != signal.SIGKILL:
            assert rc == 128 + sig, (rc, err)
        assert _wait_until(lambda: not any(_alive(c) for c in kids), 10), \
            [c for c in kids if _alive(c)]
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(10)
        _kill_all(c for c in kids if _alive(c))


#: A child that stops at a known point of ``graspplan menu``'s start (argv[2]), tells the parent
#: through a pipe (fd argv[1]) and blocks until the parent's SIGINT interrupts it.
_CTRL_C_CHILD = r"""
import os, signal, sys
fd, point, model = int(sys.argv[1]), sys.argv[2], sys.argv[3]
# Ctrl-C as a terminal's foreground program has it: a suite started as a background job
# inherits SIGINT ignored, and Python then installs no handler of its own
signal.signal(signal.SIGINT, signal.default_int_handler)

def wait_for_ctrl_c(*args, **kwargs):
    os.write(fd, b"ready\n")
    os.read(0, 1)  # stdin is a pipe nobody writes to: only the signal ends this wait
    raise SystemExit("the read ended without a signal")

if point == "import":  # while graspplan.__main__ imports graspplan.cli (no handler yet)
    import importlib.abc

    class StopAtCli(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name == "graspplan.cli":
                wait_for_ctrl_c()
            return None

    sys.meta_path.insert(0, StopAtCli())
elif point == "handlers":  # while cli.main installs its termination handlers
    import graspplan.parallel as par

    par.terminate_on_signals = wait_for_ctrl_c
elif point == "command":  # in the command's own work (the model is being read)
    import graspplan.cli.menu as menu

    menu.load_model = wait_for_ctrl_c
from graspplan.__main__ import main
raise SystemExit(main(["menu", model]))
"""


@pytest.mark.parametrize("point", ["import", "handlers", "command"])
def test_ctrl_c_while_starting_is_interrupted_not_a_traceback(point):
    """A real SIGINT, sent when the child says it stands at ``point`` (no sleeps, no race)."""
    import select

    r, w = os.pipe()
    p = _start_code(_CTRL_C_CHILD, [str(w), point, str(HAMMER)], pass_fds=(w,),
                    stdin=subprocess.PIPE)
    os.close(w)
    try:
        ready, _, _ = select.select([r], [], [], 120)
        line = os.read(r, 64) if ready else b""
        assert line == b"ready\n", (line, _read(p.err))
        p.send_signal(signal.SIGINT)
        rc, err = _finish(p)
    finally:
        os.close(r)
        if p.poll() is None:
            p.kill()
            p.wait(10)
        p.stdin.close()
    assert "Traceback" not in err, err
    assert rc == 130 and "interrupted" in err, (rc, err)
    assert _read(p.out) == ""  # no (partial) menu printed


def _start_code(code: str, args, **kw) -> subprocess.Popen:
    """``python -c CODE ARGS``, stdout and stderr in files as :func:`_start`'s."""
    import tempfile

    out, err = tempfile.TemporaryFile(), tempfile.TemporaryFile()
    p = subprocess.Popen([sys.executable, "-c", code, *args], stdout=out, stderr=err, cwd=REPO,
                         **kw)
    p.out, p.err = out, err
    return p


def test_building_the_parser_imports_no_pinocchio():
    code = ("import sys; from graspplan.cli import build_parser; build_parser(); "
            "import graspplan; print('pinocchio' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, cwd=REPO)
    assert out.returncode == 0 and out.stdout.strip() == "False", out.stderr


def test_import_graspplan_imports_no_numpy():
    code = "import sys, graspplan; print('numpy' in sys.modules); graspplan.quaternion.normalize"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, cwd=REPO)
    assert out.returncode == 0 and out.stdout.strip() == "False", out.stderr


def test_reachability_cli_defaults_are_the_study_defaults():
    import graspplan.cli.reachability as cli
    import graspplan.reachability as study

    for k in ("DEFAULT_REGION", "DEFAULT_GRID", "DEFAULT_YAWS", "DEFAULT_SAMPLES"):
        assert getattr(cli, k) == getattr(study, k), k
    from graspplan.robot.ik import PREGRASP_OFFSET

    assert cli.PREGRASP_OFFSET == PREGRASP_OFFSET


def test_a_failing_pool_terminates_its_workers_at_once():
    from graspplan.parallel import make_executor

    with pytest.raises(KeyboardInterrupt):
        with make_executor("process", 2) as ex:
            futs = [ex.submit(time.sleep, 60) for _ in range(2)]
            assert _wait_until(lambda: all(f.running() for f in futs), 30)
            workers = [p.pid for p in ex._processes.values()]
            raise KeyboardInterrupt
    assert _wait_until(lambda: not any(_alive(w) for w in workers), 5)


# ============================================================================ 3. model values
def _set(doc, path, value):
    girdle = [c["orientation"]["type"] for c in doc["clusters"]].index("girdle")
    path = [girdle if k == "GIRDLE" else k for k in path]
    d = doc
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value
    return doc


BAD_MODELS = [
    (("clusters", 0, "orientation", "concentration"), 1e300, "concentration"),
    (("clusters", 0, "orientation", "concentration"), 2e6, "concentration"),
    (("clusters", 0, "orientation", "concentration"), 10**400, "concentration"),
    (("clusters", 0, "orientation", "concentration"), True, "concentration"),
    (("version",), True, "version"),
    (("version",), 1.0, "version"),
    (("clusters", 0, "weight"), True, "weight"),
    (("selection", "seed"), True, "selection.seed"),
    (("selection", "seed"), -1, "selection.seed"),
    (("selection", "max_clusters"), 2.5, "selection.max_clusters"),
    (("selection", "restarts"), -1, "selection.restarts"),
    (("selection", "weight_ratio"), "5", "selection.weight_ratio"),
    (("provenance", "samples"), float("nan"), "provenance.samples"),
    (("clusters", 0, "position", "mean"), [True, 0, 0], "position.mean"),
    (("clusters", 0, "position", "mean"), [10**400, 0, 0], "position.mean"),
    (("clusters", 0, "position", "mean"), [1e10, 0, 0], "position.mean"),
    (("clusters", 0, "position", "mean"), ["0", 0, 0], "position.mean"),
    (("clusters", 0, "position", "covariance"), [[1, 0, 0], [0, 1, 0], [0, 0, 1e-20]],
     "ill-conditioned"),
    (("clusters", 0, "position", "covariance"), [[1, 2, 0], [0, 1, 0], [0, 0, 1]], "symmetric"),
    (("clusters", 0, "position", "covariance"), [[1, 0, 0], [0, -1, 0], [0, 0, 1]],
     "positive definite"),
    (("clusters", "GIRDLE", "orientation", "axes"), [[1, 0, 0, 0], [0, True, 0, 0]], "axes"),
    (("clusters", "GIRDLE", "orientation", "axes"), [[1, 0, 0, 0]], "axes"),
    (("geometry",), "big", "geometry"),
    (("geometry", 1, "size"), "big", "geometry[1].size"),
    (("geometry", 0, "length"), [1], "geometry[0].length"),
    (("geometry", 0, "radius"), "big", "geometry[0].radius"),
    (("geometry", 0, "radius"), -1, "geometry[0].radius"),
    (("geometry", 0, "shape"), "cone", "geometry[0].shape"),
    (("geometry", 0, "pose"), [0, 0, 0, 2, 0, 0, 0], "geometry[0].pose"),
    (("geometry", 0, "pose"), [0, 0, 0, 1, 0, 0], "geometry[0].pose"),
    (("geometry", 0, "color"), 7, "geometry[0].color"),
    (("geometry", 1, "size"), [0.1, 0.1], "geometry[1].size"),
    (("geometry", 1, "size"), [0.1, 0.1, 0], "geometry[1].size"),
    (("geometry", 0), "cylinder", "geometry[0]"),
]


@pytest.mark.parametrize("path, value, match", BAD_MODELS,
                         ids=[f"{'.'.join(map(str, p))}={str(v)[:12]}" for p, v, _ in BAD_MODELS])
def test_bad_model_values_are_refused_naming_the_key(path, value, match):
    doc = _set(hammer_doc(), path, value)
    with pytest.raises(ModelFileError, match=match.replace("[", r"\[").replace("]", r"\]")):
        from graspplan.model import model_from_dict

        model_from_dict(doc, source="m.json")


@pytest.mark.parametrize("reader", [
    ["menu"], ["plot", "-o", "{tmp}/p.png"], ["view", "--no-serve", "--html", "{tmp}/v.html"],
    ["select", "--robot", "panda", "--object-pose", POSE],
    ["reach", "--robot", "panda", "--object-pose", POSE],
    ["reachability", "--robot", "panda", "--no-plot", "--grid", 1, 1, "--yaws", 1]])
@pytest.mark.parametrize("case", ["kappa", "geometry-size", "geometry-string", "deep",
                                  "huge-int", "bool-mean"])
def test_every_reader_refuses_a_bad_model(reader, case, tmp_path, capsys):
    doc = hammer_doc()
    if case == "kappa":
        doc["clusters"][0]["orientation"]["concentration"] = 1e300
    elif case == "geometry-size":
        doc["geometry"][1]["size"] = "big"
    elif case == "geometry-string":
        doc["geometry"] = "hammer"
    elif case == "bool-mean":
        doc["clusters"][1]["position"]["mean"] = [True, False, 0]
    model = tmp_path / "m.json"
    if case == "deep":
        model.write_text(json.dumps(doc)[:-1] + ', "x": ' + "[" * 100_000 + "]" * 100_000 + "}")
    elif case == "huge-int":
        text = re.sub(r'"concentration": [0-9.e+-]+', '"concentration": ' + "9" * 400,
                      json.dumps(doc), count=1)  # an integer too large for a float
        model.write_text(text)
    else:
        write_json(model, doc)
    args = [reader[0], model] if reader[0] != "reach" else ["reach", "--model", model]
    args += [str(a).format(tmp=tmp_path) for a in reader[1:]]
    rc, _, err = run_cli(args, capsys)
    assert rc == 2, err
    assert str(model) in err


def test_deep_nesting_in_a_dict_is_refused_naming_the_key():
    from graspplan.model import model_from_dict

    doc = hammer_doc()
    x = inner = {}
    for _ in range(200):
        inner["a"] = {}
        inner = inner["a"]
    doc["notes"] = x
    with pytest.raises(ModelFileError, match="notes.a.a"):
        model_from_dict(doc)


def test_the_shipped_models_load():
    """One model per teacher object, each naming its object and every reference grasp."""
    from graspplan.model import load_model
    from graspplan.synthetic.objects import OBJECTS

    files = sorted((REPO / "models").glob("*.json"))
    assert sorted(f.stem for f in files) == sorted(OBJECTS)  # not an empty glob
    for f in files:
        m = load_model(f)
        assert m.object == f.stem, f
        names = {c.name for c in m.clusters}
        assert names == {g.name for g in OBJECTS[f.stem].grasps}, (f, names)
        assert abs(sum(c.weight for c in m.clusters) - 1) < 1e-6, f


# ============================================================================ 4. bounded sizes
BOUNDS = [
    (["learn", "d.csv", "-o", "m.json"], "--max-clusters", "1000000", "20"),
    (["learn", "d.csv", "-o", "m.json"], "--restarts", "1e9", "1000"),
    (["learn", "d.csv", "-o", "m.json"], "--restarts", "1000000000", "1000"),
    (["learn", "d.csv", "-o", "m.json"], "--workers", "0", "4096"),
    (["select", "m.json", "--robot", "panda"], "--candidates", "1000000000", "10000"),
    (["reach", "--robot", "panda"], "--candidates", "1000000000", "10000"),
    (["reach", "--robot", "panda"], "--rate", "1e9", "10000"),
    (["demos", "simulate", "hammer", "-o", "s.csv"], "--rate", "1e9", "240"),
    (["demos", "simulate", "hammer", "-o", "s.csv"], "--duration", "1e9", "3600"),
    (["demos", "simulate", "hammer", "-o", "s.csv"], "--samples", "1e9", "1000000"),
]


@pytest.mark.parametrize("cmd, opt, value, bound", BOUNDS,
                         ids=[f"{c[0]}{o}={v}" for c, o, v, _ in BOUNDS])
def test_sizes_are_bounded_and_the_bound_is_in_the_help(cmd, opt, value, bound, capsys):
    rc, _, err = run_cli([*cmd, opt, value], capsys)
    assert rc == 2 and opt in err
    sub = cmd[:2] if cmd[0] == "demos" else cmd[:1]
    rc, out, _ = run_cli([*sub, "--help"], capsys)
    assert rc == 0
    i = out.rindex(opt + " ")  # the option's entry (after the usage line)
    assert bound in " ".join(out[i:i + 300].split()), out[i:i + 300]


# ============================================================================ 5. numbers
@pytest.mark.parametrize("x", ["1e50", "1e308", "1e10", "-1001"])
def test_a_huge_demonstration_position_is_exit_2_naming_the_line(x, tmp_path, capsys):
    rows = ["x,y,z,qw,qx,qy,qz"] + ["0.01,0,0,1,0,0,0"] * 20
    rows[5] = f"0,{x},0,1,0,0,0"
    (tmp_path / "d.csv").write_text("\n".join(rows) + "\n")
    rc, _, err = run_cli(["learn", tmp_path / "d.csv", "-o", tmp_path / "m.json"], capsys)
    assert rc == 2 and "line 6" in err and "column y" in err and "1000" in err
    assert not (tmp_path / "m.json").exists()


def test_demos_convert_applies_the_position_bound(tmp_path, capsys):
    head = ("t,wrist_x,wrist_y,wrist_z,wrist_qw,wrist_qx,wrist_qy,wrist_qz,object_x,object_y,"
            "object_z,object_qw,object_qx,object_qy,object_qz")
    rows = [head] + [f"{i / 15},0,0,0,1,0,0,0,0,0,0,1,0,0,0" for i in range(30)]
    rows[3] = "0.13,0,0,0,1,0,0,0,1e200,0,0,1,0,0,0"
    (tmp_path / "raw.csv").write_text("\n".join(rows) + "\n")
    rc, _, err = run_cli(["demos", "convert", tmp_path / "raw.csv", "-o", tmp_path / "d.csv",
                          "--all"], capsys)
    assert rc == 2 and "line 4" in err and "object_x" in err
    # far apart but each within the bound: the object-frame grasp is beyond it
    rows[3] = "0.13,900,0,0,1,0,0,0,-900,0,0,1,0,0,0"
    (tmp_path / "raw.csv").write_text("\n".join(rows) + "\n")
    rc, _, err = run_cli(["demos", "convert", tmp_path / "raw.csv", "-o", tmp_path / "d.csv",
                          "--all"], capsys)
    assert rc == 2 and "frame 2" in err and not (tmp_path / "d.csv").exists()


@pytest.mark.parametrize("cmd", [
    ["learn", "d.csv", "-o", "m.json"], ["ik", "--robot", "panda", "--target", POSE],
    ["reach", "--robot", "panda", "--target", POSE], ["select", "m.json", "--robot", "panda"],
    ["demos", "simulate", "hammer", "-o", "s.csv"], ["demo", "--no-serve"]])
def test_a_negative_seed_is_exit_2(cmd, capsys):
    rc, _, err = run_cli([*cmd, "--seed", "-1"], capsys)
    assert rc == 2 and "--seed" in err


def test_json_output_is_valid_for_a_non_finite_result(capsys):
    rc, out, err = run_cli(["ik", "--robot", "panda", "--target", "1e200 0 0.3 0 1 0 0",
                            "--json", "--time-budget", "0.01"], capsys)
    assert rc == 1

    def refuse(token):
        raise AssertionError(f"non-JSON token {token}")

    doc = json.loads(out, parse_constant=refuse)
    assert doc["position_error"] is None or np.isfinite(doc["position_error"])


def test_json_safe():
    obj = {"a": float("nan"), "b": [1.0, float("inf"), np.float64(-np.inf)], "c": np.arange(2),
           "d": (np.float32(1.5), True, None, "x")}
    assert json_safe(obj) == {"a": None, "b": [1.0, None, None], "c": [0, 1],
                              "d": [1.5, True, None, "x"]}
    json.dumps(json_safe(obj), allow_nan=False)


def test_an_infinite_weight_ratio_is_refused_up_front(demos_csv, tmp_path, capsys,
                                                     monkeypatch):
    import graspplan.cli.learn as learn_cli

    calls = []

    def stub(name):
        def work(*args, **kwargs):
            calls.append(name)
            raise InputError(f"stub {name}")  # the work a refusal must not reach
        return work

    for name in ("read_demonstrations", "select_model"):
        monkeypatch.setattr(learn_cli, name, stub(name))
    out = tmp_path / "m.json"
    rc, _, err = run_cli(["learn", demos_csv, "-o", out, "--weight-ratio", "inf"], capsys)
    assert rc == 2 and "--weight-ratio" in err and "inf" in err, err
    assert calls == []  # refused before reading the demonstrations, let alone a fit
    assert not out.exists()
    rc, _, err = run_cli(["learn", demos_csv, "-o", out, "--weight-ratio", "5"], capsys)
    assert rc == 2 and calls == ["read_demonstrations"], (calls, err)  # the stubs are live


# ============================================================================ 6. robot files
def _robot(tmp_path, old, new, name="r.toml") -> Path:
    text = PANDA.read_text()
    assert old in text, old
    p = tmp_path / name
    p.write_text(text.replace(old, new, 1))
    return p


BAD_ROBOTS = [
    ("home = [", 'home = "up" #[', "home"),
    ("home = [0.0,", "home = [nan,", "home[0]"),
    ("home = [0.0,", "home = [true,", "home[0]"),
    ("velocity = [2.175,", 'velocity = ["fast",', "limits.velocity[0]"),
    ("jerk = [", 'jerk = "x" #[', "limits.jerk"),
    ("position = [0.0, 0.0, 0.0]", "position = [0.0, 0.0]", "tool_to_grasp.position"),
    ("position = [0.0, 0.0, 0.0]", 'position = "origin"', "tool_to_grasp.position"),
    ("quat_wxyz = [1.0,", "quat_wxyz = [inf,", "tool_to_grasp.quat_wxyz[0]"),
    ("panda_finger_joint1 = 0.04", 'panda_finger_joint1 = "open"',
     "locked_joints.panda_finger_joint1"),
    ('joints = ["panda_finger_joint1"', 'joints = ["no_such_joint"', "gripper.joints"),
    ('joints = ["panda_finger_joint1"', 'joints = [1', "gripper.joints[0]"),
    ("open = [0.04, 0.04]", "open = [0.04]", "gripper"),
    ("linear_velocity = 0.5", 'linear_velocity = "slow"', "cartesian.linear_velocity"),
    ('tool_frame = "panda_hand_tcp"', "tool_frame = 3", "tool_frame"),
    ("[limits]", "[limits]\nspeed = 3", "limits.speed"),
]


@pytest.mark.parametrize("old, new, key", BAD_ROBOTS, ids=[k for _, _, k in BAD_ROBOTS])
def test_bad_robot_values_are_exit_2_naming_the_key(old, new, key, tmp_path, capsys):
    robot = _robot(tmp_path, old, new)
    for cmd in (["fk", "--robot", robot, "--q", "0 0 0 -2 0 1.5 0.7"],
                ["view", HAMMER, "--robot", robot, "--no-serve", "--html", tmp_path / "v.html"]):
        rc, _, err = run_cli(cmd, capsys)
        assert rc == 2, err
        assert key in err and str(robot) in err


@pytest.mark.parametrize("content", [
    PANDA.read_text().encode("utf-16"), bytes(range(256)) * 4, b"\x00\x01name = 'x'",
    "home = [" * 5000])
def test_binary_utf16_and_garbage_robot_files_are_exit_2(content, tmp_path, capsys):
    robot = tmp_path / "r.toml"
    robot.write_bytes(content if isinstance(content, bytes) else content.encode())
    rc, _, err = run_cli(["fk", "--robot", robot, "--q", "0"], capsys)
    assert rc == 2 and str(robot) in err


def test_an_unreadable_robot_file_is_exit_2(tmp_path, capsys):
    folder = tmp_path / "r.toml"
    folder.mkdir()
    rc, _, err = run_cli(["fk", "--robot", folder, "--q", "0"], capsys)
    assert rc == 2 and str(folder) in err


def _acronym(tmp_path, **over):
    h5py = pytest.importorskip("h5py")
    path = tmp_path / "a.h5"
    t = np.tile(np.eye(4), (3, 1, 1))
    data = {"grasps/transforms": t, "grasps/qualities/flex/object_in_gripper": np.ones(3),
            "object/file": "meshes/x.obj", "object/scale": 1.0}
    data.update(over)
    with h5py.File(path, "w") as f:
        for k, v in data.items():
            if v is GROUP:
                f.create_group(k)
            else:
                f[k] = v
    return path


GROUP = object()
FAR = np.tile(np.eye(4), (3, 1, 1))
FAR[1, 0, 3] = 1e6  # a translation of 1000 km


@pytest.mark.parametrize("over, key", [
    ({"object/scale": "big"}, "object/scale"),
    ({"object/scale": np.array([1.0, 2.0])}, "object/scale"),
    ({"object/scale": -1.0}, "object/scale"),
    ({"object/scale": GROUP}, "object/scale"),
    ({"grasps/transforms": "identity"}, "grasps/transforms"),
    ({"grasps/transforms": GROUP}, "grasps/transforms"),
    ({"grasps/transforms": np.tile(np.eye(4), (3, 1, 1)).astype(complex)}, "grasps/transforms"),
    ({"grasps/transforms": np.zeros((3, 4))}, "grasps/transforms"),
    ({"grasps/transforms": FAR}, "grasps/transforms[1]"),
])
def test_bad_acronym_files_are_exit_2(over, key, tmp_path, capsys):
    path = _acronym(tmp_path, **over)
    rc, _, err = run_cli(["demos", "import-acronym", path, "-o", tmp_path / "d.csv"], capsys)
    assert rc == 2, err
    assert key in err and str(path) in err
    assert not (tmp_path / "d.csv").exists()


def test_a_good_acronym_file_still_imports(tmp_path, capsys):
    from graspplan.learn.demos import read_demonstrations

    path = _acronym(tmp_path)
    out = tmp_path / "d.csv"
    rc, text, err = run_cli(["demos", "import-acronym", path, "-o", out], capsys)
    assert rc == 0, err
    assert str(out) in text and "3 of 3 grasps" in text, text
    d = read_demonstrations(out)  # every grasp, a finite pose with a unit quaternion
    assert len(d) == 3 and np.isfinite(d.poses).all()
    np.testing.assert_allclose(np.linalg.norm(d.poses[:, 3:], axis=1), 1.0, atol=1e-9)


# ============================================================================ 7. --duration
@pytest.mark.parametrize("duration", ["0.01", "0.5", "5", "20"])
def test_a_too_short_duration_says_so(duration, tmp_path, capsys):
    rc, _, err = run_cli(["demos", "simulate", "hammer", "-o", tmp_path / "s.csv",
                          "--duration", duration], capsys)
    assert rc == 2 and "too short" in err and "zero quaternion" not in err


@pytest.mark.parametrize("duration", ["inf", "nan", "-1", "0"])
def test_a_non_finite_or_non_positive_duration_is_exit_2(duration, tmp_path, capsys):
    rc, _, err = run_cli(["demos", "simulate", "hammer", "-o", tmp_path / "s.csv",
                          "--duration", duration], capsys)
    assert rc == 2 and "--duration" in err


def test_the_shortest_duration_works_for_every_object(tmp_path, capsys):
    from graspplan.cli.demos import min_duration
    from graspplan.learn.demos import read_demonstrations
    from graspplan.synthetic.objects import OBJECTS, get_object

    for name in OBJECTS:
        obj = get_object(name)
        d = min_duration(obj)
        out = tmp_path / f"{name}.csv"
        rc, text, err = run_cli(["demos", "simulate", name, "-o", out, "--all",
                                 "--duration", f"{d}", "--rate", "1", "--json"], capsys)
        assert rc == 0, (name, err)
        doc = json.loads(text)
        rows = read_demonstrations(out)
        assert doc["rows"] == len(rows) > 0 and doc["object"] == name
        assert {g.name for g in obj.grasps} <= set(doc["labels"]), (name, doc["labels"])
        rc, _, err = run_cli(["demos", "simulate", name, "-o", tmp_path / "short.csv",
                              "--all", "--duration", f"{0.99 * d}", "--rate", "1"], capsys)
        assert rc == 2 and "too short" in err and name in err, (name, err)  # the shortest
        assert not (tmp_path / "short.csv").exists()


def test_copy_of_a_model_is_unchanged_by_validation():
    doc = hammer_doc()
    before = copy.deepcopy(doc)
    from graspplan.model import model_from_dict

    model_from_dict(doc)
    assert doc == before


# ===================================================== issue 21: what a user meets on the way
REACH_SMALL = ["reachability", HAMMER, "--robot", "panda", "--grid", 1, 1, "--yaws", 1,
               "--samples", 2, "--region", "0.45 0.45 0 0 0.1", "--executor", "serial"]


def test_reachability_draws_figures_only_with_plot(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rc, out, err = run_cli([*REACH_SMALL, "--json"], capsys)
    assert rc == 0, err
    assert json.loads(out)["heatmaps"] == []
    assert list(tmp_path.iterdir()) == []  # no reachability-*.png in the working folder
    figs = tmp_path / "figs"
    figs.mkdir()
    rc, out, err = run_cli([*REACH_SMALL, "--plot", figs / "map.png", "--json"], capsys)
    assert rc == 0, err
    written = sorted(json.loads(out)["heatmaps"])
    names = sorted(p.name for p in figs.iterdir())
    assert names == sorted(Path(p).name for p in written)
    assert {"map-handle.png", "map-overall.png"} <= set(names) and len(names) == 4
    assert all((figs / n).read_bytes().startswith(b"\x89PNG") for n in names)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figs"]  # nothing else, anywhere


def test_reachability_plot_and_no_plot_contradict(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli([*REACH_SMALL, "--plot", "map.png", "--no-plot"], capsys)
    assert rc == 2 and "--plot map.png" in err and "--no-plot" in err, err
    assert list(tmp_path.iterdir()) == []
