"""Raw world streams → object-frame grasps: the conversion, the CSV format, the dwell filter."""

from __future__ import annotations

import numpy as np
import pytest

from graspplan import quaternion as quat
from graspplan.cli import main
from graspplan.errors import DemonstrationError, InputError
from graspplan.learn.demos import read_demonstrations
from graspplan.learn.streams import (
    DEFAULT_WRIST_TO_GRASP,
    RawStream,
    convert_stream,
    dwell_mask,
    format_raw_stream,
    parse_raw_stream,
    read_raw_stream,
    split_labels,
    stream_to_object_frame,
    write_raw_stream,
)


def _random_poses(rng, n, scale=0.5):
    return np.hstack([rng.uniform(-scale, scale, (n, 3)), quat.random_uniform(rng, n)])


def _same_pose(a, b, atol=1e-9):
    assert np.allclose(a[:, :3], b[:, :3], atol=atol)
    assert np.all(quat.angle_between(a[:, 3:], b[:, 3:]) < 1e-6)


@pytest.mark.parametrize("t_sg", [DEFAULT_WRIST_TO_GRASP, None])
def test_conversion_recovers_object_frame_poses(rng, t_sg):
    n = 200
    if t_sg is None:
        t_sg = _random_poses(rng, 1, 0.1)[0]
    t_og = _random_poses(rng, n, 0.2)  # the truth
    t_wo = _random_poses(rng, n, 1.0)  # the object moves in the world
    t_ws = quat.compose_poses(quat.compose_poses(t_wo, t_og), quat.invert_pose(t_sg))
    got = stream_to_object_frame(t_ws, t_wo, t_sg)
    _same_pose(got, t_og)
    assert np.all(got[:, 3] >= 0)
    # ignoring the object's motion would be wrong
    assert not np.allclose(quat.compose_poses(t_ws, t_sg)[:, :3], t_og[:, :3], atol=1e-3)


def test_conversion_rejects_a_bad_transform():
    with pytest.raises(InputError, match="wrist_to_grasp"):
        stream_to_object_frame(np.zeros((1, 7)) + [0, 0, 0, 1, 0, 0, 0],
                               np.zeros((1, 7)) + [0, 0, 0, 1, 0, 0, 0], [0, 0, 0, 2, 0, 0, 0])


def _stream(rng, n=60, label=True):
    t = np.arange(n) / 15.0
    lab = np.array(["a"] * (n // 2) + [""] * (n - n // 2), dtype=object) if label else None
    return RawStream(t, _random_poses(rng, n), _random_poses(rng, n), lab)


def test_raw_csv_round_trip(tmp_path, rng):
    s = _stream(rng)
    path = write_raw_stream(tmp_path / "raw.csv", s)
    back = read_raw_stream(path)
    assert np.array_equal(back.t, s.t)
    assert np.allclose(back.wrist, s.wrist, atol=1e-15)
    assert np.allclose(back.object, s.object, atol=1e-15)
    assert list(back.label) == list(s.label)
    assert len(back.sha256) == 64
    assert back.rate == pytest.approx(15.0)


@pytest.mark.parametrize("mutate, match", [
    (lambda lines: [lines[0].replace("object_qz", "object_qq")] + lines[1:], "unknown column"),
    (lambda lines: [lines[0].replace(",label", "")] + [ln.rsplit(",", 1)[0] for ln in lines[1:]]
     [:1] + [",".join(lines[2].split(",")[:5])], "line 3: 5 fields"),
    (lambda lines: lines[:2] + [lines[1]] + lines[3:], "line 3, column t"),
    (lambda lines: lines[:1] + [lines[1].replace(lines[1].split(",")[4], "2.0", 1)] + lines[2:],
     "line 2: wrist quaternion"),
    (lambda lines: lines[:1] + ["x" + lines[1]] + lines[2:], "line 2, column t: not a number"),
    (lambda lines: lines[:1], "no data rows"),
])
def test_raw_csv_errors_name_the_line_and_column(rng, mutate, match):
    lines = format_raw_stream(_stream(rng)).splitlines()
    with pytest.raises(DemonstrationError, match=match):
        parse_raw_stream("\n".join(mutate(lines)) + "\n", source="raw.csv")


def test_missing_column_is_named(rng):
    text = format_raw_stream(_stream(rng, label=False))
    lines = text.splitlines()
    cut = [",".join(ln.split(",")[:-1]) for ln in lines]
    with pytest.raises(DemonstrationError, match="missing column.*object_qz"):
        parse_raw_stream("\n".join(cut))


def test_dwell_mask_drops_fast_frames():
    t = np.arange(100) / 15.0
    p = np.zeros((100, 7))
    p[:, 3] = 1
    p[40:60, 0] = np.linspace(0, 0.3, 20)  # 0.3 m in 1.3 s: a transition
    p[60:, 0] = 0.3
    keep = dwell_mask(t, p, 0.08)
    assert keep[:35].all() and keep[65:].all()
    assert not keep[42:58].any()
    assert dwell_mask(t, p, None).all()
    with pytest.raises(InputError):
        dwell_mask(t, p, 0.0)


def test_split_labels_seed_sizes(rng):
    s = split_labels(1500, rng)
    assert [int(np.sum(s == k)) for k in ("train", "val1", "val2")] == [1000, 250, 250]
    s = split_labels(60, rng)
    assert [int(np.sum(s == k)) for k in ("train", "val1", "val2")] == [40, 10, 10]


def test_convert_stream_subsamples_in_time_order(rng):
    s = _stream(rng, n=120)
    s = RawStream(s.t, s.wrist, s.wrist, s.label)  # hand = object: still, every frame dwells
    poses, split, label = convert_stream(s, n_samples=60, seed=3)
    assert poses.shape == (60, 7) and split.shape == (60,) and label.shape == (60,)
    again = convert_stream(s, n_samples=60, seed=3)
    assert np.array_equal(poses, again[0]) and np.array_equal(split, again[1])
    with pytest.raises(InputError, match="fewer than the 500 samples"):
        convert_stream(s, n_samples=500)


def test_cli_simulate_raw_then_convert_equals_simulate(tmp_path):
    raw, a, b = tmp_path / "raw.csv", tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["demos", "simulate", "hammer", "--raw", "-o", str(raw), "--seed", "4"]) == 0
    assert main(["demos", "convert", str(raw), "-o", str(a), "--seed", "4"]) == 0
    assert main(["demos", "simulate", "hammer", "-o", str(b), "--seed", "4"]) == 0
    assert a.read_bytes() == b.read_bytes()
    d = read_demonstrations(a)
    assert len(d) == 1500 and set(d.label) <= {"handle", "head-a", "head-b", ""}


def test_cli_convert_bad_input_exit_2_nothing_written(tmp_path, capsys, rng):
    bad = tmp_path / "raw.csv"
    lines = format_raw_stream(_stream(rng)).splitlines()
    bad.write_text("\n".join(lines[:5] + [lines[5].replace(lines[5].split(",")[9], "nan")]))
    out = tmp_path / "demos.csv"
    assert main(["demos", "convert", str(bad), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "raw.csv" in err and "line 6" in err and "object_y" in err
    assert not out.exists()
    assert main(["demos", "convert", str(bad), "-o", str(out), "--wrist-to-grasp", "1 2"]) == 2
    assert "--wrist-to-grasp" in capsys.readouterr().err
    assert main(["demos", "simulate", "teapot", "-o", str(out)]) == 2
    assert "available: cylinder, hammer, heat_gun, spray_bottle" in capsys.readouterr().err
    assert not out.exists()
