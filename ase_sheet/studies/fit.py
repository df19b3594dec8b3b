"""Power-law fits y = G x^p on log-log axes, with confidence intervals."""

from __future__ import annotations

import numpy as np


def loglog_fit(x, y, confidence: float = 0.95) -> dict:
    """Least-squares line through (log x, log y): slope p, prefactor G, their
    ``confidence`` intervals (Student t with n - 2 degrees of freedom), n and ``dof``
    (= n - 2: a three-point slope has one, and its t factor is 12.7 at 95 %).

    Needs at least two positive points; with exactly two (no degree of freedom) the
    intervals are undefined (NaN) and so reported.
    """
    from scipy import stats

    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError("x and y must be 1-d arrays of the same length")
    if len(x) < 2 or np.any(x <= 0) or np.any(y <= 0):
        raise ValueError("a log-log fit needs at least two points with x, y > 0")
    lx, ly = np.log(x), np.log(y)
    fit = stats.linregress(lx, ly)
    n = len(x)
    if n > 2:
        t = stats.t.ppf(0.5 + confidence / 2, n - 2)
        dp, dlg = t * fit.stderr, t * fit.intercept_stderr
    else:
        dp = dlg = float("nan")
    return {
        "slope": float(fit.slope),
        "slope_ci": [float(fit.slope - dp), float(fit.slope + dp)],
        "prefactor": float(np.exp(fit.intercept)),
        "prefactor_ci": [float(np.exp(fit.intercept - dlg)), float(np.exp(fit.intercept + dlg))],
        "r2": float(fit.rvalue**2),
        "n": n,
        "dof": n - 2,
        "confidence": confidence,
    }
