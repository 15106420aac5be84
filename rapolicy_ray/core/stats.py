"""Success rates with their uncertainty: the Wilson score interval (95%) beside every rate the project reports.

Fifty trials of a policy that succeeds 60% of the time read anywhere from about 46% to 72%; twenty
read 39-78%. A rate without its interval invites reading seed noise as a finding.
"""

from __future__ import annotations

import math
import statistics

Z95 = 1.959963984540054  # the standard normal's 97.5% quantile


def wilson(successes: int, trials: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval (lower, upper) of ``successes`` in ``trials`` (Wilson, JASA 1927)."""
    if trials <= 0 or not 0 <= successes <= trials:
        raise ValueError(f"need 0 <= successes <= trials and trials > 0, got {successes}/{trials}")
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    # At 0/n and n/n the interval touches the bound exactly; rounding must not leave it a hair off.
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == trials else min(1.0, centre + half)
    return lo, hi


def rate_text(successes: int, trials: int) -> str:
    """``"30/50 (60%, 95% CI 46-72%)"``."""
    lo, hi = wilson(successes, trials)
    return f"{successes}/{trials} ({successes / trials:.0%}, 95% CI {100 * lo:.0f}-{100 * hi:.0f}%)"


def ci_text(successes: int, trials: int) -> str:
    """``"46-72%"``: the interval alone, for table cells that show the counts beside it."""
    lo, hi = wilson(successes, trials)
    return f"{100 * lo:.0f}-{100 * hi:.0f}%"


def _betacf(x: float, a: float, b: float) -> float:
    """The continued fraction of the regularised incomplete beta (Lentz's method, Numerical Recipes' betacf)."""
    tiny = 1e-300
    c, d = 1.0, 1.0 - (a + b) * x / (a + 1.0)
    d = 1.0 / (d if abs(d) > tiny else tiny)
    f = d
    for m in range(1, 300):
        for num in (m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m)),
                    -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1))):
            d = 1.0 + num * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + num / c
            c = c if abs(c) > tiny else tiny
            f *= c * d
        if abs(c * d - 1.0) < 1e-13:
            break
    return f


def betainc(x: float, a: float, b: float) -> float:
    """The regularised incomplete beta I_x(a, b), x in [0, 1]."""
    if x <= 0.0 or x >= 1.0:
        return 0.0 if x <= 0.0 else 1.0
    front = math.exp(math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x))
    if x < (a + 1.0) / (a + b + 2.0):  # where the fraction converges fast; else by symmetry
        return front * _betacf(x, a, b) / a
    return 1.0 - front * _betacf(1.0 - x, b, a) / b


def student_t_sf(t: float, df: int) -> float:
    """P(T > t) for Student's t with ``df`` degrees of freedom: I_x(df/2, 1/2) / 2 at x = df / (df + t^2)."""
    if df < 1:
        raise ValueError(f"student_t_sf: df must be >= 1, got {df}")
    tail = betainc(df / (df + t * t), df / 2.0, 0.5) / 2.0  # P(|T| > |t|) / 2
    return tail if t >= 0 else 1.0 - tail


def paired_t(a: list[float], b: list[float]) -> tuple[float, float]:
    """One-sided paired t-test of mean(a - b) > 0 across paired seeds: (t, p). Needs at least 2 pairs."""
    if len(a) != len(b) or len(a) < 2:
        raise ValueError(f"paired_t needs two equal lists of at least 2 values, got {len(a)} and {len(b)}")
    d = [x - y for x, y in zip(a, b)]
    mean = sum(d) / len(d)
    sd = math.sqrt(sum((x - mean) ** 2 for x in d) / (len(d) - 1))
    if sd == 0:
        return (math.inf if mean > 0 else -math.inf if mean < 0 else 0.0), (0.0 if mean > 0 else 1.0 if mean < 0 else 0.5)
    t = mean / (sd / math.sqrt(len(d)))
    return t, student_t_sf(t, len(d) - 1)


def t_quantile(p: float, df: int) -> float:
    """The t with P(T > t) = 1 - p for Student's t with ``df`` degrees of freedom (p in (0.5, 1)): by bisection on
    ``student_t_sf``, which falls monotonically in t."""
    if not 0.5 < p < 1.0:
        raise ValueError(f"t_quantile: p must be in (0.5, 1), got {p}")
    lo, hi = 0.0, 1e3
    for _ in range(200):
        mid = (lo + hi) / 2.0
        lo, hi = (mid, hi) if student_t_sf(mid, df) > 1.0 - p else (lo, mid)
    return (lo + hi) / 2.0


def mean_interval(values: list[float], level: float = 0.95) -> tuple[float, float]:
    """The two-sided t-interval of the mean of ``values`` (seeds' results): mean -/+ t * sd / sqrt(n). Needs 2+."""
    if len(values) < 2:
        raise ValueError(f"mean_interval needs at least 2 values, got {len(values)}")
    n, mean = len(values), statistics.mean(values)
    half = t_quantile(0.5 + level / 2.0, n - 1) * statistics.stdev(values) / math.sqrt(n)
    return mean - half, mean + half
