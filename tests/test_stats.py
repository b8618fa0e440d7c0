"""fjr_mujoco.stats: Wilson intervals against hand-computed values, the paired bootstrap on synthetic pairs."""

import numpy as np
import pytest

from fjr_mujoco.errors import ConfigError
from fjr_mujoco.stats import median, p90, paired_bootstrap, wilson_interval


# Hand computation, z = 1.959964 (two-sided 95 %), z^2 = 3.841459:
#   centre = (p + z^2/(2n)) / (1 + z^2/n),  half = z sqrt(p(1-p)/n + z^2/(4n^2)) / (1 + z^2/n)
#   4/4:   p = 1, so lo = (1 + z^2/8 - z sqrt(z^2/64)) / (1 + z^2/4) = n / (n + z^2) = 4 / 7.841459 = 0.510109, hi = 1
#   0/10:  p = 0, so hi = z^2/n / (1 + z^2/n) = z^2 / (n + z^2) = 3.841459 / 13.841459 = 0.277533, lo = 0
#   45/50: p = 0.9, 1 + z^2/n = 1.0768292, centre = (0.9 + 0.0384146) / 1.0768292 = 0.871458,
#          half = 1.959964 sqrt(0.0018 + 0.000384146) / 1.0768292 = 1.959964 * 0.0467348 / 1.0768292 = 0.085063,
#          so (0.786395, 0.956521)
@pytest.mark.parametrize("k, n, lo, hi", [(4, 4, 0.510109, 1.0), (0, 10, 0.0, 0.277533),
                                          (45, 50, 0.786395, 0.956521)])
def test_wilson_matches_hand_computation(k, n, lo, hi):
    got = wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=5e-6)  # the hand values are rounded to 6 digits


def test_wilson_wider_at_higher_confidence_and_refuses_bad_counts():
    lo95, hi95 = wilson_interval(7, 10)
    lo99, hi99 = wilson_interval(7, 10, confidence=0.99)
    assert lo99 < lo95 < 0.7 < hi95 < hi99
    with pytest.raises(ConfigError, match="successes must be a whole number in \\[0, 10\\], got 11"):
        wilson_interval(11, 10)
    with pytest.raises(ConfigError, match="n must be a whole number >= 1, got 0"):
        wilson_interval(0, 0)
    with pytest.raises(ConfigError, match="confidence must be in"):
        wilson_interval(1, 2, confidence=1.5)


def _pairs(delta: float, n: int = 60, seed: int = 1):
    """Paired samples: a shared, widely spread sample effect s_i (the plant) and a small controller noise."""
    rng = np.random.default_rng(seed)
    s = rng.lognormal(mean=-4.0, sigma=1.0, size=n)  # errors spread over a decade, common to both controllers
    a = s + delta + 1e-4 * rng.standard_normal(n)
    b = s + 1e-4 * rng.standard_normal(n)
    return a, b


def test_paired_bootstrap_contains_true_difference_and_excludes_zero():
    delta = 2e-3
    a, b = _pairs(delta)
    r = paired_bootstrap(a, b, statistic="median", estimand="statistic_of_differences")
    assert r.low < delta < r.high
    assert r.excludes_zero and r.low > 0
    # the difference of medians (another estimand: the two medians sit on different samples) also excludes 0
    r2 = paired_bootstrap(a, b, statistic="median")
    assert r2.excludes_zero and abs(r2.estimate - delta) < 2e-4
    # the mean difference, too
    r3 = paired_bootstrap(a, b, statistic="mean", estimand="statistic_of_differences")
    assert r3.low < delta < r3.high and r3.excludes_zero


def test_paired_bootstrap_no_difference_contains_zero():
    a, b = _pairs(0.0)
    r = paired_bootstrap(a, b, statistic="median", estimand="statistic_of_differences")
    assert r.low < 0 < r.high and not r.excludes_zero


def test_paired_bootstrap_is_reproducible_and_pairing_matters():
    a, b = _pairs(2e-3)
    r1 = paired_bootstrap(a, b, estimand="statistic_of_differences", seed=3)
    r2 = paired_bootstrap(a, b, estimand="statistic_of_differences", seed=3)
    assert (r1.low, r1.high) == (r2.low, r2.high)
    # breaking the pairing (shuffling b) loses the shared sample effect: the interval widens a lot
    rng = np.random.default_rng(0)
    r_unpaired = paired_bootstrap(a, rng.permutation(b), estimand="statistic_of_differences", seed=3)
    assert (r_unpaired.high - r_unpaired.low) > 10 * (r1.high - r1.low)


def test_paired_bootstrap_refuses_bad_input():
    with pytest.raises(ConfigError, match="same samples, got 3 and 2"):
        paired_bootstrap([1, 2, 3], [1, 2])
    with pytest.raises(ConfigError, match="must be finite"):
        paired_bootstrap([1, np.inf, 3], [1, 2, 3])
    with pytest.raises(ConfigError, match="statistic 'mode' is unknown; choose one of median, mean, p90"):
        paired_bootstrap([1, 2, 3], [1, 2, 3], statistic="mode")


def test_median_and_p90():
    x = np.arange(1.0, 11.0)  # 1..10
    assert median(x) == 5.5
    assert p90(x) == pytest.approx(9.1)  # linear: 1 + 0.9 * 9 = 9.1
    assert p90([1.0, 2.0, np.inf, np.inf]) == np.inf  # diverged samples count as the worst
    assert median([1.0, 2.0, 3.0, np.inf]) == 2.5
    with pytest.raises(ConfigError, match="enter a diverged .* sample as inf"):
        median([1.0, np.nan])
