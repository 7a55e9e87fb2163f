"""S³ densities: normalisers against numerical integration, moments, exact MLE, samplers."""

import numpy as np
import pytest
from scipy import integrate

from graspplan import quaternion as Q
from graspplan.learn import distributions as D

KAPPAS = [0.0, 0.1, 1.0, 10.0, 100.0, 1000.0]


def _log_watson_integral(k):
    """log ∫_{S³} exp(k (e_w·q)²) dσ in hyperspherical coordinates:
    q = (cos ψ, sin ψ cos θ, sin ψ sin θ cos φ, sin ψ sin θ sin φ), dσ = sin²ψ sin θ dψ dθ dφ."""
    f = lambda psi: np.exp(k * (np.cos(psi) ** 2 - 1.0)) * np.sin(psi) ** 2  # noqa: E731
    pts = [1.0 / np.sqrt(k + 1.0) * c for c in (0.5, 1, 2, 4) if c / np.sqrt(k + 1.0) < np.pi / 2]
    half, _ = integrate.quad(f, 0.0, np.pi / 2, points=pts, limit=400, epsabs=0, epsrel=1e-12)
    return k + np.log(2 * half * 2.0 * 2 * np.pi)  # ψ symmetric about π/2; ∫sinθ = 2; ∫dφ = 2π


def _log_girdle_integral(k):
    """log ∫_{S³} exp(k [(e_w·q)² + (e_x·q)²]) dσ in the same coordinates (2-D quadrature)."""
    def inner(psi):
        g = lambda th: np.exp(k * (np.cos(psi) ** 2 + np.sin(psi) ** 2 * np.cos(th) ** 2 - 1.0)) \
            * np.sin(th)  # noqa: E731
        pts = [c / np.sqrt(k + 1.0) for c in (0.5, 1, 2, 4) if c / np.sqrt(k + 1.0) < np.pi / 2]
        v, _ = integrate.quad(g, 0.0, np.pi / 2, points=pts, limit=400, epsrel=1e-11)
        return 2 * v * np.sin(psi) ** 2
    pts = [c / np.sqrt(k + 1.0) for c in (0.5, 1, 2, 4) if c / np.sqrt(k + 1.0) < np.pi / 2]
    half, _ = integrate.quad(inner, 0.0, np.pi / 2, points=pts, limit=400, epsrel=1e-10)
    return k + np.log(2 * half * 2 * np.pi)


@pytest.mark.parametrize("k", KAPPAS)
def test_watson_normaliser_matches_integration(k):
    assert D.watson_log_normalizer(k) == pytest.approx(-_log_watson_integral(k), abs=1e-8)


@pytest.mark.parametrize("k", KAPPAS)
def test_girdle_normaliser_matches_integration(k):
    assert D.girdle_log_normalizer(k) == pytest.approx(-_log_girdle_integral(k), abs=1e-7)


def test_normalisers_finite_and_smooth_up_to_1e6():
    k = np.concatenate([[0.0], np.geomspace(1e-9, 1e6, 4000)])
    for f in (D.watson_log_normalizer, D.girdle_log_normalizer):
        v = f(k)
        assert np.all(np.isfinite(v))
        assert np.all(np.diff(v) < 1e-12)  # decreasing in k
    # continuous where the evaluation switches branches (series / direct / asymptotic)
    for kb in (1e-8, 1e-6, 1e-3, 1000.0):
        lo, hi = kb * (1 - 1e-9), kb * (1 + 1e-9)
        for f in (D.watson_log_normalizer, D.girdle_log_normalizer, D.watson_mean_t,
                  D.girdle_mean_t):
            # |slope| <= 1 for all four functions: a jump would exceed the step
            assert abs(f(hi) - f(lo)) < 1.01 * (hi - lo) + 1e-12 * max(1.0, abs(f(kb)))
    # large k: 1F1(1/2; 2; k) ~ e^k k^{-3/2} / √π, so log F ≈ -k + 1.5 log k - log 2π^{3/2}
    assert D.watson_log_normalizer(1e6) == pytest.approx(
        -1e6 + 1.5 * np.log(1e6) - np.log(2 * np.pi**1.5), abs=1e-5)
    assert D.girdle_log_normalizer(1e6) == pytest.approx(
        np.log(1e6) - 1e6 - D.LOG_SPHERE_AREA, rel=1e-14)


def test_monte_carlo_integrates_to_one(rng):
    """Uniform samples on S³: E[f(q)] · 2π² = 1 for random axes."""
    q = Q.random_uniform(rng, 400_000)
    u = Q.random_uniform(rng)
    axes = D.orthonormal_complement(Q.random_uniform(rng)[None])[:2]
    for k in (0.5, 3.0, 8.0):
        w = np.exp(D.watson_logpdf(q, u, k)).mean() * 2 * np.pi**2
        g = np.exp(D.girdle_logpdf(q, axes, k)).mean() * 2 * np.pi**2
        assert w == pytest.approx(1.0, abs=0.02) and g == pytest.approx(1.0, abs=0.02)


def test_antipodal_symmetry(rng):
    q = Q.random_uniform(rng, 100)
    u = Q.random_uniform(rng)
    axes = D.orthonormal_complement(Q.random_uniform(rng)[None])[:2]
    np.testing.assert_allclose(D.watson_logpdf(q, u, 30.0), D.watson_logpdf(-q, u, 30.0))
    np.testing.assert_allclose(D.watson_logpdf(q, u, 30.0), D.watson_logpdf(q, -u, 30.0))
    np.testing.assert_allclose(D.girdle_logpdf(q, axes, 30.0), D.girdle_logpdf(-q, axes, 30.0))


def test_moment_functions_limits():
    assert D.watson_mean_t(0.0) == pytest.approx(0.25)
    assert D.girdle_mean_t(0.0) == pytest.approx(0.5)
    assert 1 - D.watson_mean_t(1e6) == pytest.approx(1.5e-6, rel=1e-5)
    assert 1 - D.girdle_mean_t(1e6) == pytest.approx(1e-6, rel=1e-9)
    # E_k[t] is d/dk of the log partition function: compare with a finite difference
    for k in (0.3, 3.0, 30.0, 300.0, 3000.0):
        h = 1e-4 * max(k, 1)
        fd = -(D.watson_log_normalizer(k + h) - D.watson_log_normalizer(k - h)) / (2 * h)
        assert D.watson_mean_t(k) == pytest.approx(fd, rel=1e-6)
        fd = -(D.girdle_log_normalizer(k + h) - D.girdle_log_normalizer(k - h)) / (2 * h)
        assert D.girdle_mean_t(k) == pytest.approx(fd, rel=1e-6)


def test_exact_kappa_inverts_moments():
    k = np.concatenate([[0.0], np.geomspace(1e-4, 1e6, 2001)])
    np.testing.assert_allclose(D.watson_kappa(D.watson_mean_t(k), 1e9), k, rtol=1e-8,
                               atol=1e-9)
    np.testing.assert_allclose(D.girdle_kappa(D.girdle_mean_t(k), 1e9), k, rtol=1e-8, atol=1e-9)
    assert D.watson_kappa(1.0) == D.KAPPA_MAX and D.girdle_kappa(1.0) == D.KAPPA_MAX
    assert D.watson_kappa(0.2) == 0.0  # below the uniform value: clipped to k = 0


@pytest.mark.parametrize("k", [1.0, 3.0, 10.0, 40.0, 150.0, 500.0])
def test_watson_mle_recovers_kappa(k, rng):
    u = Q.random_uniform(rng)
    q = D.sample_watson(u, k, 20_000, rng)
    mode, k_hat = D.fit_watson(q)
    assert k_hat == pytest.approx(k, rel=0.05)
    if k >= 10:
        assert Q.angle_between(mode, u) < np.deg2rad(2.0)


@pytest.mark.parametrize("k", [1.0, 3.0, 10.0, 40.0, 150.0, 500.0])
def test_girdle_mle_recovers_kappa(k, rng):
    axes = D.orthonormal_complement(Q.random_uniform(rng)[None])[:2]
    q = D.sample_girdle(axes, k, 20_000, rng)
    axes_hat, k_hat = D.fit_girdle(q)
    assert k_hat == pytest.approx(k, rel=0.05)
    if k >= 10:  # same 2-plane: the projector matrices agree
        P, Ph = axes.T @ axes, axes_hat.T @ axes_hat
        assert np.linalg.norm(P - Ph) < 0.05


@pytest.mark.parametrize("k", [0.0, 2.0, 50.0, 1e4, 1e6])
def test_samplers_match_moments(k, rng):
    u = Q.random_uniform(rng)
    q = D.sample_watson(u, k, 40_000, rng)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0)
    t = (q @ u) ** 2
    se = t.std() / np.sqrt(len(t)) + 1e-15
    assert abs(t.mean() - D.watson_mean_t(k)) < 5 * se
    axes = D.orthonormal_complement(u[None])[:2]
    q = D.sample_girdle(axes, k, 40_000, rng)
    t = np.sum((q @ axes.T) ** 2, axis=1)
    se = t.std() / np.sqrt(len(t)) + 1e-15
    assert abs(t.mean() - D.girdle_mean_t(k)) < 5 * se


def test_weighted_mle_ignores_zero_weight_samples(rng):
    u = Q.random_uniform(rng)
    good = D.sample_watson(u, 80.0, 5000, rng)
    junk = Q.random_uniform(rng, 5000)
    q = np.vstack([good, junk])
    w = np.r_[np.ones(5000), np.zeros(5000)]
    np.testing.assert_allclose(D.fit_watson(q, w)[1], D.fit_watson(good)[1], rtol=1e-10)


def test_approximation_error_table():
    """The z-only approximations against the exact k (printed by benchmarks/kappa_approx.py).

    Watson 3/(2z): off by > 10 % below k ≈ 2.9 and again on k ≈ 3.9–8.9 (k z peaks at 1.74
    near k = 6), within 10 % beyond; girdle 1/z: off by > 10 % below k ≈ 3.7, exact for k > 40.
    """
    k = np.array([0.5, 1.0, 2.0, 3.0, 5.0, 6.0, 10.0, 32.0, 100.0, 1000.0])
    ew = D.watson_kappa_approx(D.watson_mean_t(k)) / k - 1
    eg = D.girdle_kappa_approx(D.girdle_mean_t(k)) / k - 1
    assert np.all(np.abs(ew[k >= 10]) < 0.10) and np.all(np.abs(ew[k <= 2]) > 0.10)
    assert np.all(np.abs(ew[(k == 5) | (k == 6)]) > 0.10) and abs(ew[k == 3][0]) < 0.10
    assert np.all(np.abs(eg[k >= 5]) < 0.10) and np.all(np.abs(eg[k <= 3]) > 0.10)
    assert np.all(np.abs(eg[k >= 100]) < 1e-12)
    # and the exact solver is the default everywhere
    assert D.KAPPA_METHODS["exact"] == (D.watson_kappa, D.girdle_kappa)


def test_gaussian(rng):
    mean, cov = np.array([0.1, -0.2, 0.3]), np.diag([1e-4, 4e-4, 9e-4])
    x = D.sample_gaussian(mean, cov, 50_000, rng)
    m_hat, c_hat = D.fit_gaussian(x, reg_covar=0.0)
    np.testing.assert_allclose(m_hat, mean, atol=3e-4)
    np.testing.assert_allclose(c_hat, cov, atol=3e-5)
    from scipy.stats import multivariate_normal
    np.testing.assert_allclose(D.gaussian_logpdf(x[:10], mean, cov),
                               multivariate_normal(mean, cov).logpdf(x[:10]))
    # collapsed data stays positive definite through reg_covar
    _, c = D.fit_gaussian(np.zeros((10, 3)), reg_covar=1e-7)
    assert np.all(np.linalg.eigvalsh(c) > 0)
