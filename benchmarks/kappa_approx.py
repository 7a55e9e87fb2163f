"""The z-only approximations of the concentration vs the exact MLE, as a table.

``kappa_method="approx"`` solves k from z = 1 - λ₁ (Watson) or z = 1 - λ₁ - λ₂ (girdle) in
closed form: k = 3/(2z) and k = 1/z, the leading terms of the large-k expansions on S³. The
exact k (the default) solves the moment equation. This prints the relative error of the
approximation for a range of true k (the scatter eigenvalues taken at their expectations).

Run: ``.venv/bin/python benchmarks/kappa_approx.py``
"""

import numpy as np

from graspplan.learn import distributions as D


def main():
    ks = np.array([0.1, 0.5, 1, 2, 3, 4, 6, 8, 10, 16, 32, 64, 100, 300, 1000, 1e4, 1e5])
    ew = D.watson_kappa_approx(D.watson_mean_t(ks)) / ks - 1
    eg = D.girdle_kappa_approx(D.girdle_mean_t(ks)) / ks - 1
    xw = D.watson_kappa(D.watson_mean_t(ks)) / ks - 1
    xg = D.girdle_kappa(D.girdle_mean_t(ks)) / ks - 1
    print("| true k | Watson approx 3/(2z) | Watson exact | girdle approx 1/z | girdle exact |")
    print("|---:|---:|---:|---:|---:|")
    for k, a, b, c, d in zip(ks, ew, xw, eg, xg):
        print(f"| {k:g} | {a:+.1%} | {b:+.0e} | {c:+.1%} | {d:+.0e} |")
    kk = np.geomspace(0.1, 1e5, 20001)
    for name, f, ap in (("Watson", D.watson_mean_t, D.watson_kappa_approx),
                        ("girdle", D.girdle_mean_t, D.girdle_kappa_approx)):
        err = np.abs(ap(f(kk)) / kk - 1)
        bad = kk[err > 0.10]
        print(f"{name}: approximation off by more than 10 % for k in "
              f"{_ranges(kk, err > 0.10)}; largest k with > 10 % error: {bad.max():.3g}")


def _ranges(k, mask):
    out, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = k[i]
        if not m and start is not None:
            out.append(f"[{start:.3g}, {k[i - 1]:.3g}]")
            start = None
    if start is not None:
        out.append(f"[{start:.3g}, {k[-1]:.3g}]")
    return " and ".join(out) or "none"


if __name__ == "__main__":
    main()
