"""Model selection (seed §3.2): structures, ICL, weight-ratio filter, determinism."""

import numpy as np
import pytest

from graspplan.errors import InputError
from graspplan.learn.selection import Structure, all_structures, select_model


def test_structure_count_and_parameters():
    s = all_structures(10)
    assert len(s) == 65 and len(set(s)) == 65
    assert s == sorted(s)
    assert Structure(3, 1).n_parameters == 9 * 3 + 5 + 4 * 2 + 2
    assert str(Structure(3, 1)) == "1G+2W"


def test_selection_recovers_one_girdle_two_watson(hammer_data):
    X = hammer_data[0]
    res = select_model(X[:1000], X[1000:1250], X[1250:], max_clusters=4, restarts=8, seed=1,
                       workers=1)
    assert res.structure == Structure(3, 1)
    assert len(res.results) == 14 and res.fits == 14 * 8
    best = [r for r in res.results if r.structure == res.structure][0]
    assert best.icl_val2 == min(r.icl_val2 for r in res.results if not r.filtered)
    assert sorted(res.model.orientation_types_) == ["girdle", "watson", "watson"]
    # the table holds every structure, with filtered ones flagged by their weight ratio
    for r in res.results:
        assert r.filtered == (r.weight_ratio >= 5.0)
        d = r.to_dict()
        assert set(d) >= {"clusters", "girdle", "icl_val1", "icl_val2", "weight_ratio"}


def test_filter_off_can_only_lower_the_best_icl(hammer_data):
    X = hammer_data[0]
    kw = dict(max_clusters=4, restarts=6, seed=2, workers=1)
    on = select_model(X[:1000], X[1000:1250], X[1250:], weight_ratio=5.0, **kw)
    off = select_model(X[:1000], X[1000:1250], X[1250:], weight_ratio=None, **kw)
    icl = {r.structure: r.icl_val2 for r in on.results}
    assert icl[off.structure] <= icl[on.structure]
    assert not any(r.filtered for r in off.results)


def test_same_seed_same_result_whatever_the_workers(hammer_data):
    X = hammer_data[0]
    kw = dict(max_clusters=3, restarts=5, seed=3)
    a = select_model(X[:1000], X[1000:1250], X[1250:], workers=1, **kw)
    b = select_model(X[:1000], X[1000:1250], X[1250:], workers=2, **kw)
    assert a.structure == b.structure
    np.testing.assert_array_equal(a.model.means_, b.model.means_)
    np.testing.assert_array_equal(a.model.kappas_, b.model.kappas_)
    assert [r.icl_val2 for r in a.results] == [r.icl_val2 for r in b.results]


def test_too_few_samples_skips_structures(hammer_data):
    X = hammer_data[0]
    res = select_model(X[:40], X[40:80], X[80:120], max_clusters=4, restarts=3, workers=1)
    skipped = [r for r in res.results if r.skipped]
    assert skipped and all("training samples" in r.skipped for r in skipped)
    assert all(r.structure.n_parameters > 40 for r in skipped)
    assert res.structure.n_parameters <= 40


def test_progress_callback(hammer_data):
    X = hammer_data[0]
    seen = []
    select_model(X[:1000], X[1000:1250], X[1250:], max_clusters=2, restarts=2, workers=1,
                 progress=lambda done, total, r, best: seen.append((done, total)))
    assert [d for d, _ in seen] == [1, 2, 3, 4, 5] and all(t == 5 for _, t in seen)


def test_bad_arguments(hammer_data):
    X = hammer_data[0]
    with pytest.raises(InputError, match="restarts"):
        select_model(X, X, X, restarts=0)
    with pytest.raises(InputError, match="weight_ratio"):
        select_model(X, X, X, weight_ratio=0.5)
    with pytest.raises(InputError, match="max_clusters"):
        select_model(X, X, X, max_clusters=0)
    with pytest.raises(InputError, match="val1 split"):
        select_model(X, X[:, :6], X)


def test_one_worker_starts_no_process_pool(hammer_data, monkeypatch):
    """workers=1 runs in this process: a script needs no __main__ guard (README snippet)."""
    import graspplan.parallel

    def no_pool(*a, **k):
        raise AssertionError("a process pool was started for workers=1")

    monkeypatch.setattr(graspplan.parallel, "ProcessPoolExecutor", no_pool)
    X = hammer_data[0]
    res = select_model(X[:300], X[300:400], X[400:500], max_clusters=2, restarts=2, workers=1)
    assert res.model.n_components >= 1
