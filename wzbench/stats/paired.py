"""Paired statistics: route-level paired t-test and a block (layout / town) paired bootstrap.

Differences are always B - A. A block carries all its routes (a layout carries its three weather replays and
all repetitions), so correlated replays are resampled together; the bootstrap mean of a resample is the mean
over all routes it holds.
"""
from __future__ import annotations

import numpy as np
from scipy import stats as sps

DEFAULT_RESAMPLES = 10_000
CHUNK = 2_000  # resamples drawn at a time (bounds memory)


def paired_ttest(a, b) -> dict:
    """Mean of b - a, its sample std, the paired t statistic and two-sided p (scipy.stats.ttest_rel).

    Identical inputs give t = 0, p = 1 (scipy returns NaN there); a constant non-zero difference gives
    |t| = inf, p = 0.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    d = b - a
    n = int(d.size)
    out = {"n": n, "mean_a": float(a.mean()) if n else float("nan"), "mean_b": float(b.mean()) if n else float("nan"),
           "mean_diff": float(d.mean()) if n else float("nan"),
           "std_diff": float(d.std(ddof=1)) if n > 1 else 0.0}
    if n < 2:
        out.update(t=float("nan"), p=float("nan"), df=max(n - 1, 0))
        return out
    if np.allclose(d, d[0], rtol=0, atol=1e-12):
        t = 0.0 if abs(d[0]) < 1e-12 else float(np.sign(d[0]) * np.inf)
        out.update(t=t, p=1.0 if t == 0 else 0.0, df=n - 1)
        return out
    res = sps.ttest_rel(b, a)
    out.update(t=float(res.statistic), p=float(res.pvalue), df=n - 1)
    return out


def block_sums(diff, blocks) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-block (labels, sum of differences, number of routes)."""
    diff = np.asarray(diff, dtype=float)
    labels, inv = np.unique(np.asarray(blocks), return_inverse=True)
    sums = np.bincount(inv, weights=diff, minlength=len(labels))
    counts = np.bincount(inv, minlength=len(labels)).astype(float)
    return labels, sums, counts


def block_bootstrap(diff, blocks, n_resamples: int = DEFAULT_RESAMPLES, seed: int = 0,
                    confidence: float = 0.95) -> dict:
    """Paired bootstrap of the mean difference, resampling whole blocks with replacement.

    Returns the observed mean, the percentile CI, a two-sided p for "mean = 0"
    (p = min(1, 2 * min(#(m* <= 0) + 1, #(m* >= 0) + 1) / (B + 1))), the bootstrap std error and the
    resampled means themselves (`samples`, for plots; drop it before writing JSON).
    """
    diff = np.asarray(diff, dtype=float)
    labels, sums, counts = block_sums(diff, blocks)
    k = len(labels)
    observed = float(diff.mean()) if diff.size else float("nan")
    if k == 0 or n_resamples < 1:
        raise ValueError("bootstrap needs at least one block and one resample")
    rng = np.random.default_rng(seed)
    means = np.empty(int(n_resamples))
    for start in range(0, int(n_resamples), CHUNK):
        m = min(CHUNK, int(n_resamples) - start)
        idx = rng.integers(0, k, size=(m, k))
        means[start:start + m] = sums[idx].sum(axis=1) / counts[idx].sum(axis=1)
    alpha = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(means, [alpha, 1.0 - alpha])
    tol = 1e-12
    below = int(np.sum(means <= tol))
    above = int(np.sum(means >= -tol))
    p = min(1.0, 2.0 * min(below + 1, above + 1) / (len(means) + 1))
    return {"mean_diff": observed, "ci_low": float(lo), "ci_high": float(hi), "confidence": confidence,
            "p": float(p), "se": float(means.std(ddof=1)) if len(means) > 1 else 0.0, "blocks": int(k),
            "routes": int(diff.size), "resamples": int(n_resamples), "seed": int(seed), "samples": means}


def per_block_means(diff, blocks) -> tuple[np.ndarray, np.ndarray]:
    labels, sums, counts = block_sums(diff, blocks)
    return labels, sums / counts
