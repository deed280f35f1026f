"""The statistics of a comparison and of the breakdowns: the paired difference's interval
covers the true difference of a closed-form model at its nominal rate and is narrower
than two unpaired studies' when the variants are correlated; the proportion intervals
are Newcombe's published ones; an effect that reverses with another factor is said in
words (the glove x push table of issue 25), an additive one is not; the exceedance
ranking does not read an order into a group's options."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from hammerstudy.report.breakdown import interaction_lines
from hammerstudy.study.breakdown import (
    LOWER_HALF,
    UPPER_HALF,
    Interaction,
    Split,
    Statistic,
    option_breakdown,
    splits_of,
)
from hammerstudy.study.comparison_analysis import (
    Difference,
    independent_proportion_difference,
    paired_mean_difference,
    paired_proportion_difference,
    share_less,
    unpaired_mean_difference,
)
from hammerstudy.study.distributions import parse_uncertain_factor, sample_uncertain
from hammerstudy.study.uncertainty_analysis import exceedance_ranking, wilson_interval


def _band(rate: float, trials: int) -> float:
    """Three binomial standard deviations of a coverage rate over ``trials``."""
    return 3 * math.sqrt(rate * (1 - rate) / trials)


# ------------------------------------------------------------------ a closed-form model
# y_A = 3 + x1 + 2 x2² + 0.1 e_A and y_B = 3.2 + 1.1 x1 + 2 x2² + 0.1 e_B, with x1, x2
# uniform on [0, 1] and e_A, e_B standard normal, all independent: the two variants
# share what the sample draws (x1, x2). E[y_B - y_A] = 0.2 + 0.1 E[x1] = 0.25;
# Var(y_B - y_A) = 0.01 Var(x1) + 0.02 = 0.01/12 + 0.02; Var x2² = 1/5 - 1/9.
TRUE_DIFFERENCE = 0.25
VAR_D = 0.01 / 12 + 0.02
VAR_X2SQ = 1 / 5 - 1 / 9
VAR_A = 1 / 12 + 4 * VAR_X2SQ + 0.01
VAR_B = 1.21 / 12 + 4 * VAR_X2SQ + 0.01


def _model(x1, x2, e_a, e_b):
    return 3 + x1 + 2 * x2**2 + 0.1 * e_a, 3.2 + 1.1 * x1 + 2 * x2**2 + 0.1 * e_b


def test_paired_interval_covers_the_true_difference_at_its_nominal_rate():
    """4000 independent samples of 8 pairs: the 95 % paired interval covers 0.25 at
    0.95 within three binomial sd (a normal interval, z for t, would cover 0.91)."""
    rng = np.random.default_rng(25)
    trials, n = 4000, 8
    covered = 0
    for _ in range(trials):
        a, b = _model(rng.random(n), rng.random(n), rng.standard_normal(n),
                      rng.standard_normal(n))
        d = paired_mean_difference(a, b, 0.95)
        covered += d.low <= TRUE_DIFFERENCE <= d.high
    rate = covered / trials
    assert abs(rate - 0.95) <= _band(0.95, trials), rate


def test_unpaired_interval_covers_the_true_difference_of_two_separate_studies():
    """Two independent studies (each its own samples) of 8 rows each: Welch's interval
    covers the difference of the means (0.25) at 0.95 within three binomial sd."""
    rng = np.random.default_rng(26)
    trials, n = 4000, 8
    covered = 0
    for _ in range(trials):
        a, _ = _model(rng.random(n), rng.random(n), rng.standard_normal(n),
                      rng.standard_normal(n))
        _, b = _model(rng.random(n), rng.random(n), rng.standard_normal(n),
                      rng.standard_normal(n))
        d = unpaired_mean_difference(a, b, 0.95)
        covered += d.low <= TRUE_DIFFERENCE <= d.high
    rate = covered / trials
    assert abs(rate - 0.95) <= _band(0.95, trials), rate


def test_paired_interval_is_narrower_when_the_variants_are_correlated():
    """On the same 64 samples the paired half-width is to the unpaired one as
    sd(y_B - y_A) to sqrt(Var y_A + Var y_B) (the t quantiles aside): 0.15 from the
    closed form; uncorrelated variants (independent samples each) give about 1."""
    rng = np.random.default_rng(27)
    n = 64
    ratios, independent = [], []
    for _ in range(400):
        x1, x2 = rng.random(n), rng.random(n)
        a, b = _model(x1, x2, rng.standard_normal(n), rng.standard_normal(n))
        ratios.append(paired_mean_difference(a, b).half_width
                      / unpaired_mean_difference(a, b).half_width)
        _, c = _model(rng.random(n), rng.random(n), rng.standard_normal(n),
                      rng.standard_normal(n))
        independent.append(paired_mean_difference(a, c).half_width
                           / unpaired_mean_difference(a, c).half_width)
    expected = math.sqrt(VAR_D / (VAR_A + VAR_B))
    assert np.median(ratios) == pytest.approx(expected, rel=0.1)
    assert max(ratios) < 0.5
    assert np.median(independent) == pytest.approx(1.0, abs=0.05)


def test_paired_interval_on_a_scrambled_sobol_sample_covers_at_least_nominally():
    """The designs are scrambled Sobol' samples, which vary less than independent rows:
    over 300 seeds of 32 pairs the interval covers at least at its nominal rate."""
    factors = [parse_uncertain_factor(k, {"distribution": "uniform", "low": 0.0,
                                          "high": 1.0}, nominal=0.5, is_group=False,
                                      where="test")
               for k in ("x.one", "x.two", "x.three", "x.four")]
    covered, trials = 0, 300
    for seed in range(trials):
        s = sample_uncertain(factors, 32, seed)
        u = s.matrix()
        e_a, e_b = stats.norm.ppf(u[:, 2]), stats.norm.ppf(u[:, 3])
        a, b = _model(u[:, 0], u[:, 1], e_a, e_b)
        d = paired_mean_difference(a, b)
        covered += d.low <= TRUE_DIFFERENCE <= d.high
    assert covered / trials >= 0.95 - _band(0.95, trials)


def test_paired_difference_leaves_out_a_sample_missing_under_either_variant():
    a = np.array([1.0, 2.0, np.nan, 4.0, 5.0])
    b = np.array([1.5, 2.5, 3.5, np.nan, 5.5])
    d = paired_mean_difference(a, b)
    assert d.rows == 3 and d.estimate == pytest.approx(0.5)
    assert (d.low, d.high) == pytest.approx((0.5, 0.5))  # every difference is 0.5


# ------------------------------------------------------------------ proportions
def _pairs(both: int, other_only: int, reference_only: int, neither: int):
    other = np.r_[np.ones(both), np.ones(other_only), np.zeros(reference_only),
                  np.zeros(neither)]
    reference = np.r_[np.ones(both), np.zeros(other_only), np.ones(reference_only),
                      np.zeros(neither)]
    return reference, other


def test_paired_proportion_interval_is_newcombes():
    """Fagerland, Lydersen & Laake (2017), Table 8.x, Cavo et al. (2012): 59 both, 6
    and 16 discordant, 80 neither; Newcombe's square-and-add interval -0.0621
    (-0.1186 to -0.0046)."""
    reference, other = _pairs(59, 6, 16, 80)
    d = paired_proportion_difference(reference, other, 0.5)
    assert d.estimate == pytest.approx(-0.0621, abs=5e-5)
    assert (d.low, d.high) == pytest.approx((-0.1186, -0.0046), abs=5e-5)


def test_independent_proportion_interval_is_newcombes():
    """Newcombe (1998a), Table II, example (a): 56/70 - 48/80, method 10: 0.0524 to
    0.3339."""
    other = np.r_[np.ones(56), np.zeros(14)]
    reference = np.r_[np.ones(48), np.zeros(32)]
    d = independent_proportion_difference(reference, other, 0.5)
    assert d.estimate == pytest.approx(0.2)
    assert (d.low, d.high) == pytest.approx((0.0524, 0.3339), abs=5e-5)


def test_share_less_counts_pairs_and_ties():
    a = np.array([1.0, 2.0, 3.0, 4.0, np.nan])
    b = np.array([0.5, 2.0, 3.5, 3.0, 1.0])
    s = share_less(a, b)
    assert (s.less, s.ties, s.pairs) == (2, 1, 4)
    assert (s.low, s.high) == pytest.approx(wilson_interval(2, 4))


# ------------------------------------------------------------------ interactions
def _glove_push(n: int = 64):
    """Issue 25's table as 64 paired samples, 32 at each push: P(A(8) > 5) bare/glove
    0.94/0.44 at 50 N and 0.00/0.69 at 75 N (30, 14, 0 and 22 of 32)."""
    push = np.repeat([0, 1], n // 2)
    bare, glove = np.full(n, 4.0), np.full(n, 4.0)
    bare[:30] = 6.0
    glove[:14] = 6.0
    glove[32:54] = 6.0
    split = Split("hav", ("adewusi_6dof_p50", "adewusi_6dof_p75"), push, True,
                  ("adewusi_6dof_p50", "adewusi_6dof_p75"), 1, group=True)
    return {"bare hand": bare, "air-bladder glove": glove}, split


def test_glove_push_reversal_is_said_in_words():
    values, split = _glove_push()
    lines, found = interaction_lines({"a8_m_s2": values}, [split],
                                     [Statistic("a8_m_s2", 5.0)], 0.95)
    text = "\n".join(lines)
    assert "**Air-bladder glove against bare hand: its effect on P(A(8) > 5 m/s²) " \
           "reverses with hand-arm model (`hav`):**" in text, text
    assert "0.94 → 0.44 (-0.50 [" in text and "at 6-DOF bent arm, 50 N push" in text
    assert "0.00 → 0.69 (+0.69 [" in text and "at 6-DOF bent arm, 75 N push" in text
    # the push's own effect reverses with the glove too (unpaired: different samples)
    assert "Hand-arm model (`hav`), 6-DOF bent arm, 50 N push against 6-DOF bent arm, " \
           "75 N push: its effect on P(A(8) > 5 m/s²) reverses with the variant" in text
    (paired,) = [i for i in found if i.treatment == "variant"]
    assert paired.reverses and paired.overall.sign == 0  # the marginal averages it away


def test_additive_effect_is_not_said_to_reverse():
    """The glove lowers A(8) by 1 m/s² at either push (and a continuous factor adds its
    own effect): no effect reverses, on the mean or on either probability."""
    rng = np.random.default_rng(3)
    n = 64
    push = np.repeat([0, 1], n // 2)
    hours = rng.random(n)
    bare = 4.0 + 1.5 * push + 2.0 * hours + 0.3 * rng.standard_normal(n)
    glove = bare - 1.0 + 0.3 * rng.standard_normal(n)
    splits = [Split("hav", ("adewusi_6dof_p50", "adewusi_6dof_p75"), push, True,
                    ("adewusi_6dof_p50", "adewusi_6dof_p75"), 1, group=True),
              Split("exposure.daily_hours", (LOWER_HALF, UPPER_HALF),
                    (hours >= 0.5).astype(int), False, median=0.5)]
    statistics = [Statistic("a8_m_s2"), Statistic("a8_m_s2", 2.5), Statistic("a8_m_s2", 5.0)]
    lines, found = interaction_lines({"a8_m_s2": {"bare": bare, "glove": glove}}, splits,
                                     statistics, 0.95)
    assert found and not any(i.reverses for i in found)
    assert "No effect reverses" in "\n".join(lines)
    # and every effect of the glove is negative where it is significant
    glove_effects = [d for i in found if i.treatment == "variant" for _, d in i.strata]
    assert all(d.sign <= 0 for d in glove_effects)


def test_reversal_needs_both_intervals_off_zero():
    """The rule at its threshold: an interval whose low end is just above 0 against one
    just below 0 reverses; with the first one's low end just below 0 it does not."""
    def d(low, high):
        return Difference((low + high) / 2, low, high, 10, 0.0, 0.0, 0.95, True)

    def item(first):
        return Interaction("variant", "a", "b", "hav", Statistic("m"), True,
                           (("x", first), ("y", d(-0.3, -1e-9))), d(-0.1, 0.1))

    assert item(d(1e-9, 0.3)).reverses
    assert not item(d(-1e-9, 0.3)).reverses


def test_reversal_in_an_uncertainty_study_between_two_drawn_groups():
    """One variant, two discrete factors drawn per row (glove and push): the glove's
    effect on the mean reverses with the push (unpaired, rows differ)."""
    rng = np.random.default_rng(4)
    n = 128
    glove, push = rng.integers(0, 2, n), rng.integers(0, 2, n)
    y = 5.0 + np.where(push == 0, -1.0, 1.0) * np.where(glove == 1, 1.0, 0.0) \
        + 0.2 * rng.standard_normal(n)
    splits = [Split("glove", ("none", "dong_air_bladder"), glove, True,
                    ("none", "dong_air_bladder"), 0, group=True),
              Split("hav", ("adewusi_6dof_p50", "adewusi_6dof_p75"), push, True,
                    ("adewusi_6dof_p50", "adewusi_6dof_p75"), 1, group=True)]
    lines, found = interaction_lines({"a8_m_s2": {"": y}}, splits, [Statistic("a8_m_s2")],
                                     0.95)
    text = "\n".join(lines)
    assert ("Glove (`glove`), air-bladder glove against bare hand: its effect on the "
            "mean A(8) [m/s²] reverses with hand-arm model (`hav`)") in text, text


def test_option_breakdown_is_the_rows_counts():
    values, split = _glove_push()
    frame = option_breakdown(values, [split], [2.5, 5.0]).set_index(["option", "variant"])
    r = frame.loc[("adewusi_6dof_p50", "bare hand")]
    assert (r.rows, r["exceeding_5"]) == (32, 30)
    assert (r.low_5, r.high_5) == pytest.approx(wilson_interval(30, 32))
    assert r["mean"] == pytest.approx((30 * 6 + 2 * 4) / 32)
    assert frame.loc[("adewusi_6dof_p75", "air-bladder glove"), "exceeding_5"] == 22


def test_splits_of_a_sample_halve_continuous_factors_at_their_median():
    factors = [parse_uncertain_factor("exposure.daily_hours", {"distribution": "uniform",
                                                               "low": 2.0, "high": 6.0},
                                      nominal=4.0, is_group=False, where="test"),
               parse_uncertain_factor("hav", {"distribution": "discrete", "options": {
                   "adewusi_6dof_p50": 0.5, "adewusi_6dof_p75": 0.5}},
                   nominal="adewusi_6dof_p75", is_group=True, where="test")]
    sample = sample_uncertain(factors, 64, 1)
    hours, hav = splits_of(sample)
    values = np.array([r["exposure.daily_hours"] for r in sample.rows])
    assert hours.median == pytest.approx(4.0)
    assert np.array_equal(hours.codes, (values >= 4.0).astype(int))
    assert hours.codes.sum() == 32  # a balanced 2^6-point sample
    assert hav.reference == 1 and hav.group


# ------------------------------------------------------------------ the ranking
def _group_sample(probabilities, n=256, seed=5):
    options = {f"opt{i}": p for i, p in enumerate(probabilities)}
    factors = [parse_uncertain_factor("hav", {"distribution": "discrete", "options": options},
                                      nominal="opt0", is_group=True, where="test"),
               parse_uncertain_factor("x.y", {"distribution": "uniform", "low": 0.0,
                                              "high": 1.0}, nominal=0.5, is_group=False,
                                      where="test")]
    return factors, sample_uncertain(factors, n, seed)


def test_ranking_of_a_group_does_not_depend_on_the_order_of_its_options():
    """The event happens at the middle option only. Listing the options in another
    order gives the same distance and p-value (an index would give 0.5 one way and
    1.0 another) and the group decides (p < 0.05)."""
    factors, sample = _group_sample([1 / 3, 1 / 3, 1 / 3])
    names = [r["hav"] for r in sample.rows]
    event = np.array([name == "opt1" for name in names])
    valid = np.ones(len(names), bool)
    one = exceedance_ranking(sample, event, valid, num_permutations=199)
    # the same rows with the options listed as opt1, opt0, opt2
    order = {"opt1": 0, "opt0": 1, "opt2": 2}
    reordered = parse_uncertain_factor("hav", {"distribution": "discrete", "options": {
        "opt1": 1 / 3, "opt0": 1 / 3, "opt2": 1 / 3}}, nominal="opt0", is_group=True,
        where="test")
    codes = sample.codes.copy()
    codes[:, 0] = [order[name] for name in names]
    other = type(sample)((reordered, factors[1]), sample.u, sample.rows, codes)
    two = exceedance_ranking(other, event, valid, num_permutations=199)
    assert one.loc["hav", "test"] == "options"
    assert one.loc["hav", "distance"] == pytest.approx(two.loc["hav", "distance"])
    assert one.loc["hav", "distance"] == pytest.approx(1.0)
    assert one.loc["hav", "p_value"] < 0.05 and one.index[0] == "hav"


def test_ranking_of_two_options_is_their_ks_distance():
    factors, sample = _group_sample([0.5, 0.5])
    rng = np.random.default_rng(0)
    event = (sample.codes[:, 0] == 1) & (rng.random(256) < 0.6) | (rng.random(256) < 0.2)
    valid = np.ones(256, bool)
    table = exceedance_ranking(sample, event, valid, num_permutations=99)
    codes = sample.codes[:, 0]
    ks = stats.ks_2samp(codes[event], codes[~event]).statistic
    assert table.loc["hav", "distance"] == pytest.approx(ks)
    assert table.loc["x.y", "test"] == "KS"


def test_reversal_across_the_halves_of_a_continuous_factor_is_said_in_words():
    """The glove lowers A(8) by 1 m/s² in short days and raises it by 1 m/s² in long
    ones (paired, 64 samples): the sentence names the hours' halves at their median;
    the same effect that does not depend on the hours is not said."""
    rng = np.random.default_rng(5)
    n = 64
    hours = 2.0 + 4.0 * (np.arange(n) + 0.5) / n
    long_day = hours >= 4.0
    bare = 5.0 + 0.2 * rng.standard_normal(n)
    glove = bare + np.where(long_day, 1.0, -1.0) + 0.1 * rng.standard_normal(n)
    split = Split("exposure.daily_hours", (LOWER_HALF, UPPER_HALF), long_day.astype(int),
                  False, median=4.0)
    lines, found = interaction_lines({"a8_m_s2": {"bare": bare, "glove": glove}}, [split],
                                     [Statistic("a8_m_s2")], 0.95)
    text = "\n".join(lines)
    assert ("**Glove against bare: its effect on the mean A(8) [m/s²] reverses with "
            "daily exposure time of the operator (`exposure.daily_hours`):**") in text, text
    assert "in the lower half of daily exposure time of the operator (below its median 4 h)" \
        in text
    assert "in the upper half of daily exposure time of the operator (at or above its " \
        "median 4 h)" in text
    steady = bare - 1.0 + 0.1 * rng.standard_normal(n)
    _, found = interaction_lines({"a8_m_s2": {"bare": bare, "glove": steady}}, [split],
                                 [Statistic("a8_m_s2")], 0.95)
    assert found and not any(i.reverses for i in found)
