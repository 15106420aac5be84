"""Success rates with their uncertainty: the Wilson score interval (95%) beside every rate the project reports.

Fifty trials of a policy that succeeds 60% of the time read anywhere from about 46% to 72%; twenty
read 39-78%. A rate without its interval invites reading seed noise as a finding.
"""

from __future__ import annotations

import math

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
