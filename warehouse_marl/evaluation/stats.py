"""Summary statistics of replications: mean, sample std, paired differences (and NaN-free JSON of them).

The paper's Tables 2-5 give, per scenario and measure, each policy's mean and
sample standard deviation over the replications, and the *paired* difference
of the baseline minus the other policy (``Diff. = STD - DQN``): replication
``i`` of both policies uses the same seed, so the difference is taken per seed
and its own standard deviation reported. Here the difference also gets a 95%
confidence interval from Student's t distribution.

Pure Python (``math`` only). The t quantile is computed, not tabulated: the
Student-t tail is a regularized incomplete beta function, evaluated by its
continued fraction, and the quantile is found by bisection on the tail.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

_CF_EPS = 1e-15
_CF_TINY = 1e-300
_CF_MAX_TERMS = 10_000


def mean(values: Sequence[float]) -> float:
    """The arithmetic mean.

    Args:
        values: At least one number.

    Raises:
        ValueError: ``values`` is empty.
    """
    if len(values) == 0:
        raise ValueError("mean of no values")
    return math.fsum(values) / len(values)


def sample_std(values: Sequence[float]) -> float:
    """The sample standard deviation (``ddof=1``); 0 for a single value.

    Args:
        values: At least one number.

    Raises:
        ValueError: ``values`` is empty.
    """
    m = mean(values)
    if len(values) == 1:
        return 0.0
    return math.sqrt(math.fsum((v - m) ** 2 for v in values) / (len(values) - 1))


def summarize(values: Sequence[float]) -> dict[str, float]:
    """``{"mean": .., "std": ..}`` of ``values`` (std: sample, ``ddof=1``)."""
    return {"mean": mean(values), "std": sample_std(values)}


def regularized_incomplete_beta(a: float, b: float, x: float) -> float:
    """The regularized incomplete beta function ``I_x(a, b)``.

    Evaluated by its continued fraction (modified Lentz's method), on the side
    of ``x`` where it converges fast, using ``I_x(a, b) = 1 - I_{1-x}(b, a)``.

    Args:
        a: First shape parameter, ``> 0``.
        b: Second shape parameter, ``> 0``.
        x: The argument, in ``[0, 1]``.

    Raises:
        ValueError: A parameter is out of range.
    """
    if a <= 0 or b <= 0:
        raise ValueError(f"incomplete beta needs a > 0 and b > 0, got a={a}, b={b}")
    if not 0.0 <= x <= 1.0:
        raise ValueError(f"incomplete beta needs 0 <= x <= 1, got x={x}")
    if x == 0.0 or x == 1.0:
        return x
    if x > (a + 1.0) / (a + b + 2.0):
        return 1.0 - regularized_incomplete_beta(b, a, 1.0 - x)
    log_front = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    return math.exp(log_front) * _beta_continued_fraction(a, b, x) / a


def _beta_continued_fraction(a: float, b: float, x: float) -> float:
    """``1 / (1 + d1 / (1 + d2 / (1 + ...)))``, the continued fraction of ``I_x(a, b)``.

    With ``d_{2m} = m (b - m) x / ((a + 2m - 1)(a + 2m))`` and
    ``d_{2m+1} = -(a + m)(a + b + m) x / ((a + 2m)(a + 2m + 1))``.
    """

    def guard(v: float) -> float:
        return v if abs(v) > _CF_TINY else _CF_TINY

    # Modified Lentz: f = c_k / d_k products, starting from the leading "1 + d1 / ...".
    c = 1.0
    d = 1.0 / guard(1.0 - (a + b) * x / (a + 1.0))
    f = d
    for m in range(1, _CF_MAX_TERMS):
        for coeff in (
            m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1)),
        ):
            d = 1.0 / guard(1.0 + coeff * d)
            c = guard(1.0 + coeff / c)
            f *= c * d
        if abs(c * d - 1.0) < _CF_EPS:
            return f
    raise ArithmeticError(f"incomplete beta continued fraction did not converge (a={a}, b={b}, x={x})")


def t_sf(t: float, df: float) -> float:
    """Student-t upper tail ``P(T > t)`` with ``df`` degrees of freedom.

    Args:
        t: The point.
        df: Degrees of freedom, ``> 0``.
    """
    if df <= 0:
        raise ValueError(f"degrees of freedom must be > 0, got {df}")
    if math.isinf(t):
        return 0.0 if t > 0 else 1.0
    tail = 0.5 * regularized_incomplete_beta(df / 2.0, 0.5, df / (df + t * t))
    return tail if t >= 0 else 1.0 - tail


def t_cdf(t: float, df: float) -> float:
    """Student-t distribution function ``P(T <= t)`` with ``df`` degrees of freedom."""
    if t >= 0:
        return 1.0 - t_sf(t, df)
    return t_sf(-t, df)


def t_quantile(p: float, df: float) -> float:
    """The ``p`` quantile of Student's t with ``df`` degrees of freedom.

    Solves ``P(T > t) = 1 - p`` by bisection (to about 1e-12 relative), which
    keeps precision far in the tails. ``t_quantile(0.975, 99)`` is 1.984217.

    Args:
        p: Probability, in ``(0, 1)``.
        df: Degrees of freedom, ``> 0``.

    Raises:
        ValueError: ``p`` or ``df`` out of range.
    """
    if not 0.0 < p < 1.0:
        raise ValueError(f"quantile probability must be in (0, 1), got {p}")
    if df <= 0:
        raise ValueError(f"degrees of freedom must be > 0, got {df}")
    if p == 0.5:
        return 0.0
    if p < 0.5:
        return -t_quantile(1.0 - p, df)
    tail = 1.0 - p
    lo, hi = 0.0, 1.0
    while t_sf(hi, df) > tail:
        lo, hi = hi, 2.0 * hi
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if t_sf(mid, df) > tail:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-12 * hi:
            break
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class PairedDifference:
    """The paired difference ``first - other`` over common replications.

    Attributes:
        n: Number of pairs.
        mean: Mean of the per-replication differences (the paper's "Diff.").
        std: Their sample standard deviation (``ddof=1``; 0 when ``n == 1``).
        percent: ``100 * mean / mean(first)`` (the paper's "Diff. %"); NaN
            when the first policy's mean is 0.
        ci_low: Lower end of the confidence interval of the mean difference
            (NaN when ``n == 1``).
        ci_high: Upper end (NaN when ``n == 1``).
        confidence: The interval's confidence level, e.g. 0.95.
    """

    n: int
    mean: float
    std: float
    percent: float
    ci_low: float
    ci_high: float
    confidence: float

    def as_dict(self) -> dict[str, float]:
        """The fields as a plain dict."""
        return {
            "n": self.n,
            "mean": self.mean,
            "std": self.std,
            "percent": self.percent,
            "ci_low": self.ci_low,
            "ci_high": self.ci_high,
            "confidence": self.confidence,
        }


def paired_difference(first: Sequence[float], other: Sequence[float], confidence: float = 0.95) -> PairedDifference:
    """The paired difference ``first[i] - other[i]``, its std and t confidence interval.

    The interval is ``mean +- t_{(1+confidence)/2, n-1} * std / sqrt(n)``.

    Args:
        first: The baseline's values per replication (the paper's STD).
        other: The other policy's values on the same seeds, in the same order.
        confidence: Confidence level of the interval, in ``(0, 1)``.

    Raises:
        ValueError: Empty or unequal-length inputs, or ``confidence`` out of range.
    """
    if len(first) != len(other):
        raise ValueError(f"paired values need equal lengths, got {len(first)} and {len(other)}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    diffs = [a - b for a, b in zip(first, other)]
    n = len(diffs)
    m, s = mean(diffs), sample_std(diffs)
    base = mean(first)
    percent = 100.0 * m / base if base != 0 else math.nan
    if n >= 2:
        half = t_quantile(0.5 + confidence / 2.0, n - 1) * s / math.sqrt(n)
        low, high = m - half, m + half
    else:
        low = high = math.nan
    return PairedDifference(n, m, s, percent, low, high, confidence)


def json_safe(value):
    """``value`` with every NaN float replaced by ``None``, in nested dicts and lists.

    A paired difference of one replication has a NaN interval, and JSON has no NaN: written as ``null``
    instead, entries and ``evaluate --json`` stay strict JSON.
    """
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [json_safe(v) for v in value]
    return value


__all__ = [
    "PairedDifference", "json_safe", "mean", "paired_difference", "regularized_incomplete_beta", "sample_std",
    "summarize", "t_cdf", "t_quantile", "t_sf",
]
