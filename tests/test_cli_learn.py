"""`graspplan learn` and `graspplan menu` end to end, and their bad-input handling."""

import json
import os
import pty
import subprocess
import sys

import pytest

from graspplan.cli import main
from graspplan.model import load_model

FAST = ["--max-clusters", "3", "--restarts", "4"]


def run(args, capsys):
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


def test_learn_then_menu(demos_csv, tmp_path, capsys):
    out_path = tmp_path / "hammer.json"
    rc, out, err = run(["learn", demos_csv, "-o", out_path, *FAST, "--json"], capsys)
    assert rc == 0, err
    summary = json.loads(out)
    assert summary["structure"] == "1G+2W" and summary["fits"] == 9 * 4
    model = load_model(out_path)
    assert model.object == "hammer_demos" and len(model.clusters) == 3
    assert model.selection["restarts"] == 4 and model.selection["criterion"] == "ICL"
    assert model.provenance["samples"] == {"train": 1000, "val1": 250, "val2": 250}
    assert len(model.selection["structures"]) == 9
    rc, out, err = run(["menu", out_path], capsys)
    assert rc == 0 and "girdle" in out and "watson" in out and "free axis" in out
    rc, out, err = run(["menu", out_path, "--json"], capsys)
    rows = json.loads(out)["clusters"]
    girdle = [r for r in rows if r["type"] == "girdle"][0]
    assert abs(abs(girdle["free_axis"][0]) - 1) < 0.05  # the handle turns about x


def test_byte_identical_whatever_the_workers(demos_csv, tmp_path, capsys):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert run(["learn", demos_csv, "-o", a, *FAST, "--workers", "1", "--seed", "5"],
               capsys)[0] == 0
    assert run(["learn", demos_csv, "-o", b, *FAST, "--workers", "2", "--seed", "5"],
               capsys)[0] == 0
    assert a.read_bytes() == b.read_bytes()


def test_no_filter_and_options(demos_csv, tmp_path, capsys):
    out_path = tmp_path / "m.json"
    rc, out, _ = run(["learn", demos_csv, "-o", out_path, *FAST, "--no-filter", "--json",
                      "--object", "hammer", "--icl-form", "soft"], capsys)
    assert rc == 0 and json.loads(out)["filtered"] == 0
    m = load_model(out_path)
    assert m.object == "hammer" and m.selection["weight_ratio"] is None


def _write(tmp_path, text, name="d.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("content, match", [
    ("x,y,z,qw,qx,qy\n0,0,0,1,0,0\n", "missing column"),
    ("x,y,z,qw,qx,qy,qz,foo\n0,0,0,1,0,0,0,1\n", "unknown column"),
    ("x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0,0\n0,nan,0,1,0,0,0\n", "line 3, column y"),
    ("x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0,0\n0,0,0,1.1,0,0,0\n", "line 3: quaternion"),
    ("x,y,z,qw,qx,qy,qz,split\n0,0,0,1,0,0,0,train\n0,0,0,1,0,0,0,val1\n", "val2 split is empty"),
])
def test_bad_demonstrations_exit_2_and_write_nothing(tmp_path, capsys, content, match):
    src = _write(tmp_path, content)
    out_path = tmp_path / "m.json"
    rc, out, err = run(["learn", src, "-o", out_path, *FAST], capsys)
    assert rc == 2 and out == ""
    assert match in err and "d.csv" in err
    assert not out_path.exists()


def test_failure_keeps_the_previous_model(demos_csv, tmp_path, capsys):
    out_path = tmp_path / "m.json"
    out_path.write_text("previous contents")
    bad = _write(tmp_path, "x,y,z\n1,2,3\n")
    assert run(["learn", bad, "-o", out_path, *FAST], capsys)[0] == 2
    assert out_path.read_text() == "previous contents"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".m.json")]


@pytest.mark.parametrize("args, match", [
    (["--restarts", "0"], "--restarts"),
    (["--max-clusters", "0"], "--max-clusters"),
    (["--weight-ratio", "1"], "--weight-ratio"),
    (["--workers", "0"], "--workers"),
])
def test_bad_flags(demos_csv, tmp_path, capsys, args, match):
    rc, _, err = run(["learn", demos_csv, "-o", tmp_path / "m.json", *args], capsys)
    assert rc == 2 and match in err


def test_unreadable_input_and_output_folder(demos_csv, tmp_path, capsys):
    rc, _, err = run(["learn", tmp_path / "missing.csv", "-o", tmp_path / "m.json"], capsys)
    assert rc == 2 and "cannot read" in err
    rc, _, err = run(["learn", demos_csv, "-o", tmp_path / "no" / "m.json"], capsys)
    assert rc == 2 and "does not exist" in err
    rc, _, err = run(["menu", tmp_path / "missing.json"], capsys)
    assert rc == 2 and "no such file" in err


def test_too_few_samples_are_reported(tmp_path, hammer_data, capsys):
    from graspplan.learn.demos import write_demonstrations

    p = write_demonstrations(tmp_path / "small.csv", hammer_data[0][:60])
    rc, out, err = run(["learn", p, "-o", tmp_path / "m.json", "--max-clusters", "4",
                        "--restarts", "2", "--json"], capsys)
    assert rc == 0
    skipped = json.loads(out)["skipped"]
    assert skipped and "training samples" in skipped[0]["reason"]


def test_console_script_and_progress_on_a_terminal(demos_csv, tmp_path):
    """The installed entry point, run under a pseudo-terminal: the progress line shows."""
    exe = os.path.join(os.path.dirname(sys.executable), "graspplan")
    cmd = [exe, "learn", str(demos_csv), "-o", str(tmp_path / "m.json"), *FAST]
    pid, fd = pty.fork()
    if pid == 0:  # child
        os.execv(exe, cmd)
    chunks = []
    while True:
        try:
            data = os.read(fd, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    _, status = os.waitpid(pid, 0)
    text = b"".join(chunks).decode()
    assert os.waitstatus_to_exitcode(status) == 0
    assert "structures   9/9" in text and "best ICL(val2)" in text
    # and a bad call exits 2 with the message on stderr
    r = subprocess.run([exe, "learn", str(tmp_path / "none.csv"), "-o", str(tmp_path / "x")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "cannot read" in r.stderr and r.stdout == ""


def test_learn_object_and_names_then_rename(demos_csv, tmp_path, capsys):
    """Users' own models: --object, --names (by decreasing weight), graspplan rename."""
    out_path = tmp_path / "mine.json"
    rc, out, err = run(["learn", demos_csv, "-o", out_path, *FAST, "--object", "mallet",
                        "--names", "handle", "head"], capsys)
    assert rc == 0, err
    model = load_model(out_path)
    assert model.object == "mallet"
    assert model.names == ["handle", "head", "c2"]
    w = [c.weight for c in model.clusters]
    assert w == sorted(w, reverse=True)
    assert model.cluster("handle").orientation.type == "girdle"  # the heaviest: the handle
    before = out_path.read_text()
    rc, out, err = run(["rename", out_path, "c2=head-b", "head=head-a", "--json"], capsys)
    assert rc == 0, err
    assert json.loads(out)["clusters"] == ["handle", "head-a", "head-b"]
    after = load_model(out_path)
    assert after.names == ["handle", "head-a", "head-b"]
    assert [c.weight for c in after.clusters] == w
    assert after.selection == model.selection and after.provenance == model.provenance
    # to another file; bad renames exit 2 and leave the file untouched
    other = tmp_path / "other.json"
    assert run(["rename", out_path, "handle=grip", "-o", other], capsys)[0] == 0
    assert load_model(other).names[0] == "grip" and load_model(out_path).names[0] == "handle"
    snapshot = out_path.read_text()
    for bad, match in ((["nope=x"], "no cluster 'nope'"), (["handle=head-a"], "two clusters"),
                       (["handle"], "expected OLD=NEW"), (["handle=a", "handle=b"], "twice")):
        rc, _, err = run(["rename", out_path, *bad], capsys)
        assert rc == 2 and match in err, (bad, err)
    assert out_path.read_text() == snapshot != before


def test_learn_names_errors(demos_csv, tmp_path, capsys):
    out_path = tmp_path / "m.json"
    rc, _, err = run(["learn", demos_csv, "-o", out_path, *FAST, "--names", "a", "a"], capsys)
    assert rc == 2 and "distinct" in err
    rc, _, err = run(["learn", demos_csv, "-o", out_path, *FAST, "--names", *"abcd"], capsys)
    assert rc == 2 and "4 names but 3 clusters" in err and not out_path.exists()


@pytest.mark.parametrize("command", ["learn", "experiment"])
def test_help_states_every_default(command):
    """Every option's help names its default (and units where it has them)."""
    import argparse

    from graspplan.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    p = sub.choices[command]
    for a in p._actions:
        if not a.option_strings or a.dest in ("help", "json") or a.required:
            continue
        assert a.help and "default" in a.help, f"{command} {a.option_strings[0]}: {a.help!r}"
    text = p.format_help()
    if command == "experiment":
        assert "[s]" in text and "[m/s]" in text
