"""Statistics for comparing controllers: success-rate intervals and paired differences (pure functions).

A comparison a reviewer accepts reports, per controller, a success rate with its interval and, per pair of
controllers run on the SAME samples (the same perturbed plants, seeds and references), an interval of the
difference of a statistic, resampled in pairs so that the sample-to-sample spread common to both controllers
cancels.

:func:`wilson_interval`
    the Wilson score interval of a binomial proportion k/n (E. B. Wilson, "Probable inference, the law of
    succession, and statistical inference", JASA 22, 1927): well behaved at k = 0 and k = n, where the normal
    ("Wald") interval collapses to a point.
:func:`paired_bootstrap`
    a bootstrap interval of stat(a) - stat(b) (or of stat(a - b)) with the pairs (a_i, b_i) resampled together
    (:func:`scipy.stats.bootstrap` with ``paired=True``), from a fixed seed: the same inputs give the same
    interval.
:func:`median`, :func:`p90`
    the summary statistics of an error column; a diverged sample should enter as ``inf`` (worst), not NaN.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats as _st

from fjr_mujoco.errors import ConfigError

STATISTICS = ("median", "mean", "p90")
ESTIMANDS = ("difference_of_statistics", "statistic_of_differences")


def _z(confidence: float) -> float:
    if not (0.0 < confidence < 1.0):
        raise ConfigError(f"confidence must be in (0, 1), got {confidence}")
    return float(_st.norm.ppf(0.5 + confidence / 2))


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """(lo, hi) of the Wilson score interval of the success rate successes / n.

    With p = k/n and z the two-sided normal quantile of ``confidence`` (1.95996 for 0.95):
    centre = (p + z^2/(2n)) / (1 + z^2/n), half-width = z sqrt(p(1-p)/n + z^2/(4n^2)) / (1 + z^2/n).
    Refuses n < 1 and k outside [0, n]."""
    if int(n) != n or n < 1:
        raise ConfigError(f"wilson_interval: n must be a whole number >= 1, got {n}")
    if int(successes) != successes or not 0 <= successes <= n:
        raise ConfigError(f"wilson_interval: successes must be a whole number in [0, {n}], got {successes}")
    z = _z(confidence)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # exact ends at k = 0 and k = n (the formula gives them up to rounding)
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return lo, hi


def _quantile(x, q: float) -> float:
    a = np.asarray(x, dtype=float).ravel()
    if a.size == 0:
        raise ConfigError("a statistic of an empty sample is undefined")
    if np.any(np.isnan(a)):
        raise ConfigError("the sample holds NaN; enter a diverged (or failed) sample as inf (the worst value)")
    # numpy's linear interpolation (method "linear") by hand: np.quantile computes a_lo + (a_hi - a_lo) * frac,
    # which is NaN at an exact position next to an inf (inf * 0), e.g. the median of [1, 2, inf]
    s = np.sort(a)
    h = (s.size - 1) * q
    lo = int(math.floor(h))
    frac = h - lo
    if frac == 0.0 or lo + 1 >= s.size:
        return float(s[lo])
    if math.isinf(s[lo + 1]):  # between a finite (or infinite) value and inf: inf
        return math.inf
    return float(s[lo] + (s[lo + 1] - s[lo]) * frac)


def median(x) -> float:
    """Median of ``x`` (1-D; ``inf`` allowed for diverged samples, NaN refused)."""
    return _quantile(x, 0.5)


def p90(x) -> float:
    """90th percentile of ``x`` (linear interpolation; ``inf`` allowed, NaN refused)."""
    return _quantile(x, 0.9)


def _stat_fn(statistic: str):
    if statistic == "median":
        return lambda v, axis=-1: np.median(v, axis=axis)
    if statistic == "mean":
        return lambda v, axis=-1: np.mean(v, axis=axis)
    if statistic == "p90":
        return lambda v, axis=-1: np.quantile(v, 0.9, axis=axis)
    raise ConfigError(f"statistic '{statistic}' is unknown; choose one of {', '.join(STATISTICS)}")


@dataclass(frozen=True)
class PairedDifference:
    """A paired bootstrap interval: estimate, [low, high] at ``confidence``, of ``estimand`` for ``statistic``
    on n pairs (a_i, b_i); ``method`` is the bootstrap method that produced the interval; ``excludes_zero`` says
    whether the interval lies strictly on one side of 0 (a difference at that confidence)."""

    estimate: float
    low: float
    high: float
    confidence: float
    n: int
    statistic: str
    estimand: str
    method: str
    n_resamples: int
    seed: int

    @property
    def excludes_zero(self) -> bool:
        return self.low > 0 or self.high < 0

    def as_dict(self) -> dict:
        return {**asdict(self), "excludes_zero": self.excludes_zero}


def paired_bootstrap(a, b, *, statistic: str = "median", estimand: str = "difference_of_statistics",
                     confidence: float = 0.95, n_resamples: int = 9999, seed: int = 0,
                     method: str = "BCa") -> PairedDifference:
    """Bootstrap interval of the difference between controllers A and B measured on the same n samples.

    a, b: (n,) the metric of A and of B on sample i (same i = same plant, seed and reference); finite values
    only (a diverged sample has no error to difference: decide first how to count it, e.g. compare success
    rates with :func:`wilson_interval` and the errors on the samples both controllers survived).
    statistic: "median", "mean" or "p90". estimand: "difference_of_statistics" = stat(a) - stat(b) (what a table
    of per-controller medians shows), or "statistic_of_differences" = stat(a - b). The pairs are resampled
    together (``scipy.stats.bootstrap(..., paired=True)``) with ``np.random.default_rng(seed)``: reproducible.
    method: "BCa" (default; falls back to "percentile" when BCa is undefined, e.g. a degenerate resample
    distribution, said in ``method``), "percentile" or "basic".
    """
    x = np.asarray(a, dtype=float).ravel()
    y = np.asarray(b, dtype=float).ravel()
    if x.shape != y.shape:
        raise ConfigError(f"paired_bootstrap: a and b must hold the same samples, got {x.size} and {y.size} values")
    if x.size < 2:
        raise ConfigError(f"paired_bootstrap: needs at least 2 pairs, got {x.size}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ConfigError("paired_bootstrap: a and b must be finite (a diverged sample has no error to difference)")
    if estimand not in ESTIMANDS:
        raise ConfigError(f"estimand '{estimand}' is unknown; choose one of {', '.join(ESTIMANDS)}")
    f = _stat_fn(statistic)
    if estimand == "difference_of_statistics":
        def stat(u, v, axis=-1):
            return f(u, axis=axis) - f(v, axis=axis)
    else:
        def stat(u, v, axis=-1):
            return f(u - v, axis=axis)
    estimate = float(stat(x, y))
    used = method
    ci = None
    if np.all(x - y == (x - y)[0]) and estimand == "statistic_of_differences":
        lo = hi = estimate  # every difference equal: no spread to resample
    else:
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # BCa's degenerate-distribution warning: handled below
            res = _st.bootstrap((x, y), stat, paired=True, vectorized=True, confidence_level=confidence,
                                n_resamples=n_resamples, method=method, rng=np.random.default_rng(seed))
            ci = res.confidence_interval
            if method == "BCa" and not (np.isfinite(ci.low) and np.isfinite(ci.high)):
                used = "percentile (BCa undefined)"
                res = _st.bootstrap((x, y), stat, paired=True, vectorized=True, confidence_level=confidence,
                                    n_resamples=n_resamples, method="percentile", rng=np.random.default_rng(seed))
                ci = res.confidence_interval
        lo, hi = float(ci.low), float(ci.high)
    return PairedDifference(estimate=estimate, low=lo, high=hi, confidence=float(confidence), n=int(x.size),
                            statistic=statistic, estimand=estimand, method=used, n_resamples=int(n_resamples),
                            seed=int(seed))


__all__ = ["ESTIMANDS", "STATISTICS", "PairedDifference", "median", "p90", "paired_bootstrap", "wilson_interval"]
