"""The Wilson interval printed beside every success rate, on counts whose interval is known."""

import pytest

from rapolicy_ray.core.stats import ci_text, mean_interval, paired_t, rate_text, student_t_sf, t_quantile, wilson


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


@pytest.mark.parametrize("t, df, p", [(2.776, 4, 0.025), (2.132, 4, 0.050), (1.533, 4, 0.100), (12.706, 1, 0.025),
                                      (2.228, 10, 0.025), (0.0, 4, 0.5), (-2.132, 4, 0.950)])
def test_student_t_tail_matches_the_tables(t, df, p):
    # Upper-tail probabilities of the printed t tables (the critical values at 2.5%, 5%, 10%).
    assert student_t_sf(t, df) == pytest.approx(p, abs=2e-4)


def test_paired_t_is_one_sided_on_the_pairs_differences():
    t, p = paired_t([40, 42, 44, 41, 43], [39, 40, 41, 38, 40])  # differences 1, 2, 3, 3, 3
    assert t == pytest.approx(2.4 / (0.894427 / 5 ** 0.5), rel=1e-5) and p < 0.01
    assert paired_t([39, 40, 41, 38, 40], [40, 42, 44, 41, 43])[1] > 0.99  # the other direction
    # The same means, unpaired noise: a large seed effect shared by both is removed by the pairing.
    assert paired_t([30, 45, 38], [29, 44, 36])[1] < paired_t([30, 45, 38], [36, 29, 44])[1]
    with pytest.raises(ValueError, match="two equal lists"):
        paired_t([1, 2], [1])


@pytest.mark.parametrize("df, q", [(1, 12.706), (2, 4.303), (4, 2.776), (10, 2.228)])
def test_the_t_quantile_is_the_printed_tables_975_value(df, q):
    assert t_quantile(0.975, df) == pytest.approx(q, abs=1e-3)


def test_the_interval_of_a_cells_mean_over_seeds():
    lo, hi = mean_interval([26, 23, 17, 17, 19])  # h5-person-rapolicy's five seeds: 20.4 +/- 2.776 * 3.975 / sqrt 5
    assert (lo + hi) / 2 == pytest.approx(20.4) and hi - lo == pytest.approx(2 * 2.776 * 3.97492 / 5 ** 0.5, rel=1e-3)
    assert mean_interval([1, 1, 1]) == (1.0, 1.0)  # no spread, no width
    with pytest.raises(ValueError, match="at least 2 values"):
        mean_interval([3])
