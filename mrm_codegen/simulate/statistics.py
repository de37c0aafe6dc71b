"""Statistics over collision seeds (``simulate --seeds N``, issue 21 item 2; docs/simulation.md "Over seeds").

* Each Table 2 entry over the seeds: the mean with its two-sided 95 % Student-t interval,
  mean ± t(0.975, n − 1) · sd / √n (sd with ddof 1), over the seeds on which the run is a performance figure
  (it neither diverged nor lost tracking on that joint; the others are counted, not averaged).
* Each relative change of a method vs another (``(x − y) / y`` per seed, paired: the same seed, so the same
  collisions) as the mean of the per-seed changes with its t-interval, over the seeds on which both runs are
  valid.
* A paired test per joint and quantity: the two-sided Wilcoxon signed-rank test of the per-seed differences
  x − y (``scipy.stats.wilcoxon``): its exact null distribution when n ≤ 50 and no difference is zero or tied,
  else the normal approximation (zero differences dropped, ``zero_method="wilcox"``); recorded per test.
* α = :data:`ALPHA` family-wise: the p-values of all the tests reported together are Holm-adjusted
  (:func:`holm`), and a change is "significant" when its adjusted p is below α; otherwise "no significant
  difference" with its p. Both p-values are recorded.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy import stats as sps

ALPHA = 0.05
CONFIDENCE = 0.95
EXACT_MAX_N = 50


def t_interval(values: Sequence[float], confidence: float = CONFIDENCE) -> dict[str, float | int | None]:
    """n, mean, sd (ddof 1), half width and (lo, hi) of the two-sided Student-t interval of the mean; the
    interval is None for fewer than two values, everything but n for none."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    n = int(x.size)
    if n == 0:
        return {"n": 0, "mean": None, "sd": None, "half_width": None, "lo": None, "hi": None}
    mean = float(np.mean(x))
    if n < 2:
        return {"n": 1, "mean": mean, "sd": None, "half_width": None, "lo": None, "hi": None}
    sd = float(np.std(x, ddof=1))
    half = float(sps.t.ppf(0.5 + confidence / 2, n - 1) * sd / math.sqrt(n))
    return {"n": n, "mean": mean, "sd": sd, "half_width": half, "lo": mean - half, "hi": mean + half}


def wilcoxon(x: Sequence[float], y: Sequence[float]) -> tuple[float | None, str | None]:
    """(two-sided p, method) of the signed-rank test of the paired differences x − y; (1.0, "all equal")
    when every difference is zero, (None, None) without a pair."""
    d = np.asarray(x, dtype=float) - np.asarray(y, dtype=float)
    if d.size == 0:
        return None, None
    nz = d[d != 0]
    if nz.size == 0:
        return 1.0, "all equal"
    exact = nz.size == d.size and nz.size <= EXACT_MAX_N and np.unique(np.abs(nz)).size == nz.size
    method = "exact" if exact else "approx"
    res = sps.wilcoxon(d, zero_method="wilcox", alternative="two-sided", method=method)
    return float(res.pvalue), method


def holm(pvalues: Sequence[float | None]) -> list[float | None]:
    """Holm's step-down adjusted p-values (None stays None and is not counted in the family)."""
    idx = [k for k, p in enumerate(pvalues) if p is not None]
    m = len(idx)
    order = sorted(idx, key=lambda k: pvalues[k])  # type: ignore[arg-type, return-value]
    out: list[float | None] = [None] * len(pvalues)
    running = 0.0
    for rank, k in enumerate(order):
        running = max(running, min(1.0, (m - rank) * float(pvalues[k])))  # type: ignore[arg-type]
        out[k] = running
    return out


def relative_change(x: Sequence[float | None], y: Sequence[float | None]) -> dict:
    """Per seed (x − y)/y over the seeds where both are finite and y ≠ 0 (the others: None), its
    t-interval, and the Wilcoxon test of x − y on the same seeds."""
    per_seed: list[float | None] = []
    xs, ys = [], []
    for a, b in zip(x, y, strict=True):
        if a is None or b is None or not (math.isfinite(a) and math.isfinite(b)) or b == 0:
            per_seed.append(None)
            continue
        per_seed.append((a - b) / b)
        xs.append(a)
        ys.append(b)
    p, method = wilcoxon(xs, ys)
    return {"per_seed": per_seed, **t_interval([r for r in per_seed if r is not None]), "wilcoxon_p": p,
            "wilcoxon_method": method}
