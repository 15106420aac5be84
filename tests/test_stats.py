"""The Wilson interval printed beside every success rate, on counts whose interval is known."""

import pytest

from rapolicy_ray.core.stats import ci_text, rate_text, wilson


@pytest.mark.parametrize("s, n, lo, hi", [(0, 20, 0.0, 0.1611), (10, 20, 0.2993, 0.7007), (20, 20, 0.8389, 1.0),
                                          (30, 50, 0.4618, 0.7239), (1, 50, 0.0035, 0.1050)])
def test_wilson_interval_on_known_counts(s, n, lo, hi):
    got = wilson(s, n)
    assert got == pytest.approx((lo, hi), abs=1e-4)
    assert got[0] <= s / n <= got[1]


def test_the_interval_narrows_with_trials_and_is_written_beside_the_rate():
    assert wilson(10, 20)[1] - wilson(10, 20)[0] > wilson(25, 50)[1] - wilson(25, 50)[0]
    assert rate_text(30, 50) == "30/50 (60%, 95% CI 46-72%)" and ci_text(0, 20) == "0-16%"
    with pytest.raises(ValueError, match="successes <= trials"):
        wilson(21, 20)
