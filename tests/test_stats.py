import math
import warnings

import numpy as np
import pytest
from scipy import stats as sps

from team.experiments import stats as S

PERIODS = np.array([5.0, 15.0, 25.0, 35.0, 45.0, 55.0])
BASE = 60.0 - 12.0 * np.log(PERIODS)


def test_spearman_strictly_decreasing_is_minus_one():
    rho, p = S.spearman(PERIODS, 100.0 / PERIODS)
    assert rho == pytest.approx(-1.0, abs=1e-12)
    assert p < 0.01
    rho, _ = S.spearman(PERIODS, PERIODS**2)
    assert rho == pytest.approx(1.0, abs=1e-12)


def test_spearman_ties_match_hand_ranks():
    x = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    y = np.array([3.0, 1.0, 1.0, 2.0, 5.0])  # tie -> average ranks
    ry = np.array([4.0, 1.5, 1.5, 3.0, 5.0])
    rx = np.arange(1.0, 6.0)
    expected = np.corrcoef(rx, ry)[0, 1]
    rho, _ = S.spearman(x, y)
    assert rho == pytest.approx(expected, abs=1e-12)


def test_spearman_constant_is_nan_without_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rho, p = S.spearman([1, 2, 3, 4], [2, 2, 2, 2])
    assert math.isnan(rho) and math.isnan(p)


def test_spearman_bad_input():
    with pytest.raises(ValueError, match="same length"):
        S.spearman([1, 2, 3], [1, 2])
    with pytest.raises(ValueError, match="empty"):
        S.spearman([], [])
    with pytest.raises(ValueError, match="NaN"):
        S.spearman([1, 2, np.nan], [1, 2, 3])


def test_mean_ci_matches_hand_t_interval():
    v = np.array([12.0, 15.5, 9.0, 14.0, 11.5])
    m, lo, hi = S.mean_ci(v, level=0.95)
    n = v.size
    se = np.std(v, ddof=1) / np.sqrt(n)
    h = sps.t.ppf(0.975, n - 1) * se
    assert m == pytest.approx(v.mean())
    assert lo == pytest.approx(v.mean() - h, rel=1e-12)
    assert hi == pytest.approx(v.mean() + h, rel=1e-12)
    # hand numbers: mean 12.4, s = sqrt(24.7/4) = 2.48495..., t(0.975, 4) = 2.7764...
    assert m == pytest.approx(12.4)
    assert hi - lo == pytest.approx(2 * 2.776445 * 2.484955 / np.sqrt(5), rel=1e-5)
    # 90% interval is narrower
    _, lo90, hi90 = S.mean_ci(v, level=0.90)
    assert lo < lo90 < hi90 < hi


def test_mean_ci_single_value_and_errors():
    assert S.mean_ci([4.2]) == (4.2, 4.2, 4.2)
    with pytest.raises(ValueError, match="empty"):
        S.mean_ci([])
    with pytest.raises(ValueError, match="level"):
        S.mean_ci([1, 2], level=1.5)
    with pytest.raises(ValueError, match="1-D"):
        S.mean_ci([[1, 2], [3, 4]])


def _shares(noise_sd, n_seeds, seed):
    rng = np.random.default_rng(seed)
    return BASE[None, :] + rng.normal(0.0, noise_sd, size=(n_seeds, PERIODS.size))


def test_bootstrap_spearman_point_and_containment():
    share = _shares(4.0, 8, seed=1)
    rho, lo, hi = S.bootstrap_spearman_ci(PERIODS, share, n_boot=1000, rng=42)
    expected, _ = S.spearman(PERIODS, share.mean(axis=0))
    assert rho == pytest.approx(expected, abs=1e-12)
    assert -1.0 <= lo <= rho <= hi <= 1.0


def test_bootstrap_spearman_narrows_with_consistent_seeds():
    noisy = _shares(12.0, 6, seed=2)
    tight = _shares(0.5, 6, seed=2)
    _, lo_n, hi_n = S.bootstrap_spearman_ci(PERIODS, noisy, n_boot=1000, rng=0)
    r_t, lo_t, hi_t = S.bootstrap_spearman_ci(PERIODS, tight, n_boot=1000, rng=0)
    assert (hi_t - lo_t) < (hi_n - lo_n)
    assert r_t == pytest.approx(-1.0) and lo_t == pytest.approx(-1.0)
    assert hi_n - lo_n > 0.1


def test_bootstrap_spearman_reproducible_and_generator():
    share = _shares(5.0, 5, seed=3)
    a = S.bootstrap_spearman_ci(PERIODS, share, n_boot=500, rng=7)
    b = S.bootstrap_spearman_ci(PERIODS, share, n_boot=500,
                                rng=np.random.default_rng(7))
    assert a == b


def test_bootstrap_spearman_replicates_by_hand():
    # a tiny hand-rolled bootstrap with the same generator stream must match
    share = _shares(6.0, 4, seed=4)
    n_boot = 300
    rho, lo, hi = S.bootstrap_spearman_ci(PERIODS, share, n_boot=n_boot,
                                          level=0.9, rng=11)
    gen = np.random.default_rng(11)
    idx = gen.integers(0, share.shape[0], size=(n_boot, share.shape[0]))
    reps = []
    for row in idx:
        r = sps.spearmanr(PERIODS, share[row].mean(axis=0)).statistic
        if np.isfinite(r):
            reps.append(r)
    elo, ehi = np.quantile(reps, [0.05, 0.95])
    assert lo == pytest.approx(elo, abs=1e-9)
    assert hi == pytest.approx(ehi, abs=1e-9)


def test_bootstrap_spearman_single_seed():
    share = _shares(3.0, 1, seed=5)
    rho, lo, hi = S.bootstrap_spearman_ci(PERIODS, share, n_boot=50, rng=0)
    assert lo == rho == hi


def test_bootstrap_spearman_bad_input():
    with pytest.raises(ValueError, match="columns"):
        S.bootstrap_spearman_ci(PERIODS, np.zeros((3, 4)), rng=0)
    with pytest.raises(ValueError, match="2-D"):
        S.bootstrap_spearman_ci(PERIODS, np.zeros((2, 3, 6)), rng=0)
    with pytest.raises(ValueError, match="empty"):
        S.bootstrap_spearman_ci(PERIODS, np.zeros((0, 6)), rng=0)
    with pytest.raises(ValueError, match="empty"):
        S.bootstrap_spearman_ci([], np.zeros((2, 0)), rng=0)
    with pytest.raises(ValueError, match="rng"):
        S.bootstrap_spearman_ci(PERIODS, np.zeros((2, 6)))
    with pytest.raises(ValueError, match="n_boot"):
        S.bootstrap_spearman_ci(PERIODS, np.zeros((2, 6)), n_boot=0, rng=0)


def test_bootstrap_mean_ci():
    rng = np.random.default_rng(8)
    v = rng.normal(10.0, 2.0, size=30)
    m, lo, hi = S.bootstrap_mean_ci(v, n_boot=2000, level=0.95, rng=1)
    assert m == pytest.approx(v.mean())
    assert lo < m < hi
    # close to the t interval for a normal sample of 30
    _, tlo, thi = S.mean_ci(v)
    assert (hi - lo) == pytest.approx(thi - tlo, rel=0.2)
    assert S.bootstrap_mean_ci([3.0], n_boot=10, level=0.9, rng=0) == (3.0, 3.0, 3.0)
    with pytest.raises(ValueError, match="empty"):
        S.bootstrap_mean_ci([], n_boot=10, level=0.9, rng=0)
    with pytest.raises(TypeError):
        S.bootstrap_mean_ci([1.0, 2.0], n_boot=10, level=0.9, rng="seed")


# ---------------------------------------------------------------- bounded intervals of a share


@pytest.mark.parametrize("method", ["auto", "t", "bootstrap"])
def test_two_seed_share_interval_stays_within_0_and_100(method):
    iv = S.bounded_mean_ci([1.0, 40.0], method=method, rng=np.random.default_rng(0))
    assert 0.0 <= iv.lo <= iv.mean <= iv.hi <= 100.0
    assert iv.mean == pytest.approx(20.5) and iv.n == 2 and iv.small


def test_two_seed_t_interval_is_clipped_and_marked():
    m, lo, hi = S.mean_ci([1.0, 40.0])
    assert lo < 0.0 and hi > 100.0  # the unclipped t-interval of 2 seeds leaves the scale
    iv = S.bounded_mean_ci([1.0, 40.0])  # auto: t under SMALL_SAMPLE seeds
    assert iv.method == "t" and iv.clipped
    assert (iv.lo, iv.hi) == (0.0, 100.0)
    unbounded = S.bounded_mean_ci([1.0, 40.0], bounds=None)
    assert unbounded.lo == pytest.approx(lo) and unbounded.hi == pytest.approx(hi) and not unbounded.clipped


def test_bounded_interval_equals_t_interval_when_inside():
    v = [40.0, 42.0, 41.0]
    iv = S.bounded_mean_ci(v)
    assert (iv.mean, iv.lo, iv.hi) == pytest.approx(S.mean_ci(v)) and not iv.clipped


def test_bounded_interval_bootstraps_from_five_seeds_reproducibly():
    v = [1.0, 3.0, 40.0, 2.0, 0.0]
    a = S.bounded_mean_ci(v, rng=np.random.default_rng(np.random.SeedSequence(5)))
    b = S.bounded_mean_ci(v, rng=np.random.default_rng(np.random.SeedSequence(5)))
    assert a == b and a.method == "bootstrap" and not a.small
    assert 0.0 <= a.lo <= a.hi <= 40.0  # a percentile bootstrap stays within the values
    with pytest.raises(ValueError, match="rng"):
        S.bounded_mean_ci(v)  # the bootstrap needs an explicit generator


def test_bounded_interval_single_seed_and_bad_input():
    iv = S.bounded_mean_ci([7.0])
    assert (iv.lo, iv.mean, iv.hi, iv.method, iv.small) == (7.0, 7.0, 7.0, "single", False)
    with pytest.raises(ValueError, match="bounds"):
        S.bounded_mean_ci([-1.0, 5.0])  # a negative share is a bug, not a sample
    with pytest.raises(ValueError, match="method"):
        S.bounded_mean_ci([1.0, 2.0], method="normal")
    with pytest.raises(ValueError, match="bounds"):
        S.bounded_mean_ci([1.0, 2.0], bounds=(5, 5))
