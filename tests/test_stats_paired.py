"""Paired statistics: t-test edge cases, blocked bootstrap against scipy.stats.bootstrap, known effects."""
import numpy as np
import pytest
from scipy import stats as sps

from wzbench.stats.paired import block_bootstrap, paired_ttest


def _layout_design(n_layouts, seed=0, layout_sd=10.0, route_sd=2.0):
    rng = np.random.default_rng(seed)
    blocks = np.repeat(np.arange(n_layouts), 3)
    diff = np.repeat(rng.normal(2.0, layout_sd, n_layouts), 3) + rng.normal(0, route_sd, 3 * n_layouts)
    return diff, blocks


def test_ttest_matches_scipy_and_identical_inputs_give_p1():
    rng = np.random.default_rng(1)
    a = rng.uniform(0, 100, 60)
    b = a + rng.normal(3, 5, 60)
    r = paired_ttest(a, b)
    ref = sps.ttest_rel(b, a)
    assert r["mean_diff"] == pytest.approx(np.mean(b - a))
    assert r["t"] == pytest.approx(ref.statistic) and r["p"] == pytest.approx(ref.pvalue)
    same = paired_ttest(a, a)
    assert same["mean_diff"] == 0 and same["t"] == 0 and same["p"] == 1.0
    shift = paired_ttest(a, a + 5)
    assert shift["mean_diff"] == pytest.approx(5) and shift["p"] == 0.0


def test_identical_inputs_bootstrap_zero_and_p1():
    res = block_bootstrap(np.zeros(30), np.repeat(np.arange(10), 3), 500, seed=3)
    assert res["mean_diff"] == 0 and res["ci_low"] == 0 and res["ci_high"] == 0 and res["p"] == 1.0


def test_bootstrap_is_seeded():
    d, b = _layout_design(20)
    r1, r2 = block_bootstrap(d, b, 1000, seed=7), block_bootstrap(d, b, 1000, seed=7)
    assert np.array_equal(r1["samples"], r2["samples"])
    assert not np.array_equal(r1["samples"], block_bootstrap(d, b, 1000, seed=8)["samples"])


def test_layout_bootstrap_matches_scipy_bootstrap_on_layout_means():
    d, b = _layout_design(76, seed=2)
    ours = block_bootstrap(d, b, 10_000, seed=0)
    layout_means = d.reshape(-1, 3).mean(axis=1)
    ref = sps.bootstrap((layout_means,), np.mean, n_resamples=10_000, method="percentile",
                        confidence_level=0.95, random_state=np.random.default_rng(123))
    se = ref.standard_error
    assert ours["mean_diff"] == pytest.approx(layout_means.mean())
    assert ours["se"] == pytest.approx(se, rel=0.05)
    # percentile endpoints agree within Monte-Carlo error (a few % of a standard error x 10k resamples)
    assert abs(ours["ci_low"] - ref.confidence_interval.low) < 0.1 * se
    assert abs(ours["ci_high"] - ref.confidence_interval.high) < 0.1 * se


def test_known_effect_recovered():
    # B = A + 5 DS on every route of 20 of 60 layouts: mean dDS = 5 * 20/60
    n = 60
    d = np.zeros(3 * n)
    d[: 3 * 20] = 5.0
    res = block_bootstrap(d, np.repeat(np.arange(n), 3), 4000, seed=1)
    assert res["mean_diff"] == pytest.approx(5 / 3)
    assert res["ci_low"] < 5 / 3 < res["ci_high"] and res["ci_low"] > 0 and res["p"] < 0.01


def test_ci_shrinks_with_more_layouts():
    widths = []
    for n in (12, 48, 192):
        d, b = _layout_design(n, seed=n)
        r = block_bootstrap(d, b, 3000, seed=0)
        widths.append(r["ci_high"] - r["ci_low"])
    assert widths[0] > widths[1] > widths[2]
    assert widths[0] / widths[2] == pytest.approx(4.0, rel=0.35)  # ~ sqrt(192 / 12)


def test_blocked_and_unblocked_differ_with_correlated_replays():
    d, b = _layout_design(76, seed=5, layout_sd=10.0, route_sd=1.0)
    blocked = block_bootstrap(d, b, 4000, seed=0)
    unblocked = block_bootstrap(d, np.arange(d.size), 4000, seed=0)
    wb = blocked["ci_high"] - blocked["ci_low"]
    wu = unblocked["ci_high"] - unblocked["ci_low"]
    assert wb > 1.4 * wu  # ~ sqrt(3) when the three replays of a layout are nearly identical
    # independent replays: the two agree
    rng = np.random.default_rng(9)
    d2 = rng.normal(0, 10, 228)
    w2b = np.ptp([block_bootstrap(d2, b, 4000, seed=0)[k] for k in ("ci_low", "ci_high")])
    w2u = np.ptp([block_bootstrap(d2, np.arange(228), 4000, seed=0)[k] for k in ("ci_low", "ci_high")])
    assert w2b == pytest.approx(w2u, rel=0.15)


def test_unequal_block_sizes_mean_over_routes():
    d = np.array([1.0, 1.0, 1.0, 1.0, 10.0])
    b = np.array([0, 0, 0, 0, 1])
    r = block_bootstrap(d, b, 2000, seed=0)
    assert r["mean_diff"] == pytest.approx(d.mean())
    assert r["blocks"] == 2 and r["routes"] == 5
