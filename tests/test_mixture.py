"""PoseMixture: EM monotonicity, recovery, degenerate data, sklearn-like API."""

import warnings

import numpy as np
import pytest

from graspplan import quaternion as Q
from graspplan.errors import ConvergenceWarning, InputError, NotFittedError
from graspplan.learn import PoseMixture
from graspplan.learn import _batch_em as bem
from graspplan.learn.distributions import gaussian_logpdf, girdle_logpdf, watson_logpdf


def _direct_log_prob(mix, X):
    cols = []
    for k in range(mix.n_components):
        lg = gaussian_logpdf(X[:, :3], mix.means_[k], mix.covariances_[k])
        if mix.orientation_types_[k] == "girdle":
            lo = girdle_logpdf(X[:, 3:], mix.axes_[k], mix.kappas_[k])
        else:
            lo = watson_logpdf(X[:, 3:], mix.axes_[k, 0], mix.kappas_[k])
        cols.append(np.log(mix.weights_[k]) + lg + lo)
    return np.array(cols).T


def _match(fitted, truth):
    """Permutation of fitted components matching the truth's by position."""
    d = np.linalg.norm(fitted.means_[:, None] - truth.means_[None], axis=2)
    return np.argmin(d, axis=0)


def test_linear_feature_form_equals_direct_densities(truth, hammer_data):
    X = hammer_data[0][:200]
    np.testing.assert_allclose(truth._log_prob(X), _direct_log_prob(truth, X), atol=1e-9)
    assert truth.score_samples(X).shape == (200,)
    np.testing.assert_allclose(truth.predict_proba(X).sum(axis=1), 1.0)


def test_em_never_lowers_the_likelihood(hammer_data):
    X = hammer_data[0][:1000]
    for n_girdle in (0, 1, 3):
        m = PoseMixture(4, n_girdle=n_girdle, max_iter=1, warm_start=True, random_state=3)
        lls = []
        for _ in range(40):
            m.fit(X)
            lls.append(m.lower_bound_)
        assert np.all(np.diff(lls) >= -1e-9 * np.abs(lls[1:])), np.diff(lls).min()


@pytest.mark.parametrize("dtype, tol", [(np.float64, 1e-6), (np.float32, 1e-3)])
def test_batched_em_is_monotone(hammer_data, rng, dtype, tol):
    """Six fits at once (0..5 girdle components of 5). Double precision: monotone up to the
    effect of reg_covar (~1e-7); single precision (the selection's search phase): up to the
    rounding of its log-densities (~1e-4 per sample), well below the tol=1e-3 stopping rule."""
    X = hammer_data[0][:1000]
    F = bem.pose_features(X, X[:, :3].mean(0)).astype(dtype)
    girdle = np.arange(5)[None] < np.arange(6)[:, None]
    init = bem.kmeans_init(F, X, girdle.copy(), rng, reg_covar=1e-7)
    history = []
    res = bem.run_em(F, init, tol=0.0, max_iter=30,
                     callback=lambda it, p, ll: history.append(ll.copy()))
    h = np.array(history)
    assert h.shape == (31, 6)
    assert np.all(np.diff(h, axis=0) >= -tol)
    assert np.all(h[-1] > h[0] + 0.05)  # and it did improve
    assert np.all(res.n_iter == 30) and not np.any(res.converged)


def test_sample_then_fit_recovers_three_clusters(truth, hammer_data):
    X = hammer_data[0]
    m = PoseMixture(3, n_girdle=1, n_init=10, random_state=0).fit(X)
    assert m.converged_
    idx = _match(m, truth)
    assert [m.orientation_types_[i] for i in idx] == list(truth.orientation_types_)
    np.testing.assert_allclose(m.weights_[idx], truth.weights_, atol=0.04)
    np.testing.assert_allclose(m.means_[idx], truth.means_, atol=3e-3)
    np.testing.assert_allclose(m.kappas_[idx], truth.kappas_, rtol=0.2)
    for i, k in zip(idx, range(3)):
        if truth.orientation_types_[k] == "watson":
            assert Q.angle_between(m.axes_[i, 0], truth.axes_[k, 0]) < np.deg2rad(5)
        else:
            P, Pt = m.axes_[i].T @ m.axes_[i], truth.axes_[k].T @ truth.axes_[k]
            assert np.linalg.norm(P - Pt) < 0.1
    # generalises: the held-out likelihood is as good as the truth's
    assert m.score(X[-300:]) > truth.score(X[-300:]) - 0.2


def test_fit_predict_equals_fit_then_predict(hammer_data):
    X = hammer_data[0][:600]
    a = PoseMixture(3, n_girdle=1, random_state=5).fit_predict(X)
    b = PoseMixture(3, n_girdle=1, random_state=5).fit(X).predict(X)
    np.testing.assert_array_equal(a, b)


def test_seeded_fit_is_reproducible(hammer_data):
    X = hammer_data[0][:600]
    a = PoseMixture(3, n_girdle=1, n_init=4, random_state=7).fit(X)
    b = PoseMixture(3, n_girdle=1, n_init=4, random_state=7).fit(X)
    np.testing.assert_array_equal(a.means_, b.means_)
    np.testing.assert_array_equal(a.kappas_, b.kappas_)


def test_sample_shapes_and_labels(truth, rng):
    X, labels = truth.sample(1000, rng)
    assert X.shape == (1000, 7) and labels.shape == (1000,)
    np.testing.assert_allclose(np.linalg.norm(X[:, 3:], axis=1), 1.0)
    assert np.bincount(labels, minlength=3).min() > 200
    # samples classify back to their cluster
    assert np.mean(truth.predict(X) == labels) > 0.97


def test_collapsed_and_empty_components_do_not_crash(rng):
    # every pose identical: the Gaussian collapses to reg_covar, k hits kappa_max
    X = np.tile([0.1, 0.2, 0.3, 1.0, 0.0, 0.0, 0.0], (200, 1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        m = PoseMixture(3, n_girdle=1, n_init=3, random_state=0).fit(X)
    assert np.all(np.isfinite(m.means_)) and np.all(np.isfinite(m.kappas_))
    assert np.all(np.linalg.eigvalsh(m.covariances_) > 0)
    assert np.all(m.kappas_ <= m.kappa_max)
    assert np.all(np.isfinite(m.score_samples(X)))
    # two tight clusters fitted with 6 components: some get (almost) nothing
    a = np.tile([0.0, 0, 0, 1, 0, 0, 0], (100, 1))
    b = np.tile([0.5, 0, 0, 0, 1, 0, 0], (100, 1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        m = PoseMixture(6, n_init=2, random_state=1).fit(np.vstack([a, b]))
    assert np.all(np.isfinite(m.weights_)) and abs(m.weights_.sum() - 1) < 1e-9


def test_convergence_warning(hammer_data):
    with pytest.warns(ConvergenceWarning, match="did not converge"):
        PoseMixture(5, n_girdle=2, max_iter=2, tol=1e-12, random_state=0).fit(hammer_data[0])


def test_bic_icl_and_parameter_count(truth, hammer_data):
    X = hammer_data[0][:500]
    assert truth._n_parameters() == 9 * 3 + 5 + 4 * 2 + 2
    bic = truth.bic(X)
    assert bic == pytest.approx(-2 * truth.score_samples(X).sum() + 42 * np.log(500))
    # ICL = BIC + 2 EC with EC >= 0; the soft EC (Shannon entropy of the responsibilities)
    # is >= the MAP EC (-log max_k t_nk, the min-entropy), so BIC <= ICL(map) <= ICL(soft)
    icl, soft = truth.icl(X), truth.icl(X, form="soft")
    assert bic <= icl + 1e-9 <= soft + 2e-9
    t = truth.predict_proba(X)
    map_ec = -np.log(t.max(axis=1)).sum()
    soft_ec = -np.sum(np.where(t > 0, t * np.log(np.where(t > 0, t, 1.0)), 0.0))
    assert soft_ec >= map_ec >= 0
    assert icl == pytest.approx(bic + 2 * map_ec, rel=1e-9)
    assert soft == pytest.approx(bic + 2 * soft_ec, rel=1e-9)
    # well separated clusters: ICL barely exceeds BIC
    assert icl - bic < 0.05 * abs(bic)


def test_errors():
    with pytest.raises(NotFittedError):
        PoseMixture(2).predict(np.zeros((1, 7)))
    with pytest.raises(InputError, match="n_girdle"):
        PoseMixture(2, n_girdle=3).fit(np.tile([0, 0, 0, 1, 0, 0, 0.0], (10, 1)))
    with pytest.raises(InputError, match="shape"):
        PoseMixture(1).fit(np.zeros((10, 6)))
    with pytest.raises(InputError, match="row 1"):
        PoseMixture(1).fit([[0, 0, 0, 1, 0, 0, 0], [0, 0, np.nan, 1, 0, 0, 0]])
    with pytest.raises(InputError, match="kappa_method"):
        PoseMixture(1, kappa_method="magic").fit(np.tile([0, 0, 0, 1, 0, 0, 0.0], (10, 1)))


def _with_kappas(mix, kappas, **kwargs):
    ax = [mix.axes_[k] if t == "girdle" else mix.axes_[k, :1]
          for k, t in enumerate(mix.orientation_types_)]
    return PoseMixture.from_parameters(mix.weights_, mix.means_, mix.covariances_,
                                       mix.orientation_types_, ax, kappas, **kwargs)


def test_approx_kappa_method_is_off_by_its_documented_error(truth):
    """kappa_method="approx": k = 3/(2z) (Watson), 1/z (girdle). At low k it is off from the
    exact MLE by exactly the error benchmarks/kappa_approx.py tabulates for that k."""
    from graspplan.learn import distributions as D

    low = _with_kappas(truth, [4.0, 6.0, 8.0])  # girdle k=4 (+8 %), Watson 6 (-14 %), 8 (-10 %)
    X, _ = low.sample(6000, np.random.default_rng(1))
    a = _with_kappas(truth, [4.0, 6.0, 8.0], kappa_method="approx", warm_start=True).fit(X)
    e = _with_kappas(truth, [4.0, 6.0, 8.0], warm_start=True).fit(X)
    documented = {"watson": lambda k: D.watson_kappa_approx(D.watson_mean_t(k)) / k - 1,
                  "girdle": lambda k: D.girdle_kappa_approx(D.girdle_mean_t(k)) / k - 1}
    for k, t in enumerate(truth.orientation_types_):
        err = documented[t](e.kappas_[k])
        assert abs(err) > 0.05, (t, e.kappas_[k])  # a regime where the two differ
        assert a.kappas_[k] / e.kappas_[k] - 1 == pytest.approx(err, abs=5e-3), t


def test_subspace_iteration_is_a_generalised_m_step(rng):
    """From any start the Ritz values never decrease (so EM's objective cannot), and from a
    nearby start they reach the exact top eigenpairs."""
    A = rng.standard_normal((500, 4, 6))
    S = A @ np.swapaxes(A, 1, 2)
    S /= np.trace(S, axis1=1, axis2=2)[:, None, None]
    l1, l2, axes = bem._top2_eigh(S)
    U = np.broadcast_to(np.eye(4)[:2], (500, 2, 4)).copy()
    r1 = np.einsum("ki,kij,kj->k", U[:, 0], S, U[:, 0])
    r12 = r1 + np.einsum("ki,kij,kj->k", U[:, 1], S, U[:, 1])
    a1, a2, ax = bem._top2_subspace(S, U, steps=1)
    assert np.all(a1 >= r1 - 1e-12) and np.all(a1 + a2 >= r12 - 1e-12)
    np.testing.assert_allclose(np.linalg.norm(ax, axis=2), 1.0)
    np.testing.assert_allclose(np.sum(ax[:, 0] * ax[:, 1], axis=1), 0.0, atol=1e-12)
    near = axes + 0.01 * rng.standard_normal(axes.shape)
    b1, b2, bx = bem._top2_subspace(S, near, steps=30)
    np.testing.assert_allclose(b1, l1, atol=1e-6)
    np.testing.assert_allclose(b1 + b2, l1 + l2, atol=1e-6)


def test_scikit_learn_clone_and_params(hammer_data):
    """scikit-learn's estimator contract: get_params / set_params, clone, fit keeps them."""
    from sklearn.base import clone

    m = PoseMixture(4, n_girdle=1, max_iter=50, random_state=0)
    params = m.get_params()
    assert params["n_components"] == 4 and params["n_girdle"] == 1 and params["max_iter"] == 50
    c = clone(m)
    assert c is not m and c.get_params() == params
    assert not hasattr(c, "weights_")
    assert m.set_params(max_iter=60, tol=1e-4) is m and m.max_iter == 60 and m.tol == 1e-4
    with pytest.raises(InputError, match="no parameter 'n_clusters'"):
        m.set_params(n_clusters=3)
    # fit never rewrites a hyperparameter, even for a mixture built from parameters
    fitted = PoseMixture(3, n_girdle=1, random_state=0).fit(hammer_data[0][:300])
    assert fitted.get_params()["n_components"] == 3 and fitted.n_girdle == 1
    rebuilt = clone(fitted)
    assert rebuilt.get_params() == fitted.get_params()
    np.testing.assert_array_equal(rebuilt.fit(hammer_data[0][:300]).means_, fitted.means_)


def test_fit_does_not_overwrite_hyperparameters(hammer_data):
    m = PoseMixture(3, n_girdle=1, random_state=0)
    before = m.get_params()
    m.fit(hammer_data[0][:300])
    assert m.get_params() == before
    m.set_params(n_components=2, n_girdle=0).fit(hammer_data[0][:300])
    assert m.weights_.shape == (2,) and m.orientation_types_ == ("watson", "watson")
