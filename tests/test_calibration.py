"""sim.evaluation.calibration: statistics with known answers (pair counts, textbook Wilson
intervals, analytic perfect-predictor AUCs), the cluster bootstrap, and the stratified set."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from scipy.stats import spearmanr

from sim.evaluation.calibration import (
    _Cells,
    _observed,
    brier,
    calibration,
    calibration_report,
    reliability_bins,
    roc_auc,
    stratified_selection,
)


def _pair_count_auc(scores, labels):
    """AUC by brute force: over all (positive, negative) pairs, 1 if ordered, 1/2 if tied."""
    pos = [s for s, y in zip(scores, labels) if y]
    neg = [s for s, y in zip(scores, labels) if not y]
    wins = sum(1.0 if p > n else 0.5 if p == n else 0.0 for p, n in itertools.product(pos, neg))
    return wins / (len(pos) * len(neg))


def _repeats(p_f, repeats, parts=None, seed=0):
    """Trials of grasps with P_F ``p_f`` (G,), ``repeats`` each, outcomes Bernoulli(P_F):
    (score, outcome, part, grasp), each (G * repeats,)."""
    p_f = np.asarray(p_f, dtype=float)
    part = np.zeros(len(p_f), dtype=int) if parts is None else np.asarray(parts)
    score = np.repeat(p_f, repeats)
    outcome = np.random.default_rng(seed).random(len(score)) < score
    return score, outcome, np.repeat(part, repeats), np.repeat(np.arange(len(p_f)), repeats)


def _report(score, outcome, part, grasp, seed=1, **kw):
    return calibration_report(score, outcome, part, grasp, np.random.default_rng(seed), **kw)


# ----------------------------------------------------------------------------- Brier


def test_brier_of_known_vectors():
    # (0.9-1)^2 + (0.2-0)^2 + (0.5-1)^2 + (1-0)^2 = 0.01 + 0.04 + 0.25 + 1 = 1.30, / 4
    assert brier([0.9, 0.2, 0.5, 1.0], [1, 0, 1, 0]) == pytest.approx(0.325, abs=1e-15)
    assert brier([1.0, 0.0], [True, False]) == 0.0
    assert brier([0.0, 1.0], [True, False]) == 1.0
    assert brier([], []) is None


def test_brier_rejects_bad_input():
    with pytest.raises(ValueError):
        brier([1.2], [1])
    with pytest.raises(ValueError):
        brier([0.5, 0.5], [1])
    with pytest.raises(ValueError):
        brier([0.5], [2])


# ----------------------------------------------------------------------------- ROC AUC


def test_auc_perfectly_separated_and_reversed():
    scores = [0.1, 0.2, 0.3, 0.7, 0.8]
    assert roc_auc(scores, [0, 0, 0, 1, 1]) == 1.0
    assert roc_auc(scores, [1, 1, 1, 0, 0]) == 0.0


def test_auc_with_ties():
    # pairs (pos, neg): (0.5, 0.1) 1, (0.5, 0.5) 1/2, (0.9, 0.1) 1, (0.9, 0.5) 1 -> 3.5 / 4
    assert roc_auc([0.1, 0.5, 0.5, 0.9], [0, 1, 0, 1]) == 0.875
    # every score equal: every pair ties
    assert roc_auc([0.4] * 5, [1, 0, 1, 0, 0]) == 0.5


def test_auc_one_class_is_none():
    assert roc_auc([0.1, 0.9], [1, 1]) is None
    assert roc_auc([0.1, 0.9], [False, False]) is None
    assert roc_auc([], []) is None


def test_auc_matches_the_pair_count_on_random_tied_data():
    rng = np.random.default_rng(3)
    for _ in range(20):
        n = int(rng.integers(2, 40))
        scores = rng.integers(0, 6, n) / 5.0  # many ties
        labels = rng.random(n) < 0.4
        if labels.all() or not labels.any():
            continue
        assert roc_auc(scores, labels) == pytest.approx(_pair_count_auc(scores, labels),
                                                        abs=1e-12)


# ----------------------------------------------------------------------------- bins


def test_reliability_bins_of_known_data():
    p_f = [0.0, 0.05, 0.1, 0.3, 0.35, 0.999, 1.0, 1.0]
    success = [0, 1, 1, 1, 0, 1, 1, 0]
    bins = reliability_bins(p_f, success)
    assert len(bins) == 10
    assert [(b["lo"], b["hi"]) for b in bins] == [(k / 10, (k + 1) / 10) for k in range(10)]
    assert [b["count"] for b in bins] == [2, 1, 0, 2, 0, 0, 0, 0, 0, 3]
    assert bins[0]["mean_p_f"] == pytest.approx(0.025) and bins[0]["success_rate"] == 0.5
    assert bins[1]["mean_p_f"] == 0.1 and bins[1]["success_rate"] == 1.0  # 0.1 opens bin 1
    assert bins[3]["mean_p_f"] == pytest.approx(0.325) and bins[3]["success_rate"] == 0.5
    assert bins[9]["mean_p_f"] == pytest.approx(2.999 / 3)  # 1.0 is in the last, closed bin
    assert bins[9]["success_rate"] == pytest.approx(2 / 3)
    for empty in (bins[2], bins[4], bins[8]):
        assert empty["mean_p_f"] is None and empty["success_rate"] is None


def test_reliability_bins_other_counts_and_edges():
    bins = reliability_bins([0.5, 0.25, 0.75], [1, 0, 1], bins=4)
    assert [b["count"] for b in bins] == [0, 1, 1, 1]  # each edge value opens the upper bin
    assert reliability_bins([], [], bins=3) == [
        {"lo": lo, "hi": hi, "count": 0, "mean_p_f": None, "success_rate": None,
         "success_lo": None, "success_hi": None}
        for lo, hi in ((0.0, 1 / 3), (1 / 3, 2 / 3), (2 / 3, 1.0))]
    with pytest.raises(ValueError):
        reliability_bins([0.5], [1], bins=0)


def test_calibration_object():
    doc = calibration([0.9, 0.2, 0.5, 1.0], [True, False, True, False])
    assert list(doc) == ["trials", "positives", "brier", "roc_auc", "bins"]
    assert doc["trials"] == 4 and doc["positives"] == 2
    assert doc["brier"] == pytest.approx(0.325)
    assert doc["roc_auc"] == pytest.approx(_pair_count_auc([0.9, 0.2, 0.5, 1.0], [1, 0, 1, 0]))
    assert sum(b["count"] for b in doc["bins"]) == 4
    empty = calibration([], [])
    assert empty["brier"] is None and empty["roc_auc"] is None and empty["trials"] == 0



def test_reliability_bins_carry_wilson_intervals():
    # bin 0: 0 of 10 lifted; bin 5: 5 of 10; bin 9: 10 of 10 (textbook Wilson 95 % values)
    p_f = [0.05] * 10 + [0.55] * 10 + [0.95] * 10
    success = [0] * 10 + [1, 0] * 5 + [1] * 10
    bins = reliability_bins(p_f, success)
    assert (bins[0]["success_lo"], bins[0]["success_hi"]) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert (bins[5]["success_lo"], bins[5]["success_hi"]) == pytest.approx((0.2366, 0.7634),
                                                                           abs=1e-4)
    assert (bins[9]["success_lo"], bins[9]["success_hi"]) == pytest.approx((0.7225, 1.0), abs=1e-4)
    assert bins[3]["success_lo"] is None and bins[3]["success_hi"] is None
    # explicit edges
    edges = reliability_bins([0.1, 0.5, 0.9], [0, 1, 1], bins=[0.0, 0.5, 1.0])
    assert [b["count"] for b in edges] == [1, 2]


# ----------------------------------------------------------------------------- the report


def test_report_auc_is_the_pair_count_pooled_and_within_part():
    rng = np.random.default_rng(5)
    n = 120
    score = rng.integers(0, 8, n) / 7.0  # many ties, scores vary between a grasp's trials
    outcome = rng.random(n) < 0.5
    part = rng.choice(["a", "b", "c"], n)
    grasp = rng.integers(0, 15, n)
    r = _report(score, outcome, part, grasp, resamples=20, draws=20)
    assert r["auc"]["value"] == pytest.approx(_pair_count_auc(score, outcome), abs=1e-12)
    assert r["auc"]["value"] == pytest.approx(roc_auc(score, outcome), abs=1e-12)
    wins = pairs = 0.0
    for entry, name in zip(r["per_part"], ["a", "b", "c"]):
        mine = part == name
        auc = _pair_count_auc(score[mine], outcome[mine])
        n_pos = outcome[mine].sum()
        assert entry["part"] == name and entry["trials"] == mine.sum()
        assert entry["successes"] == n_pos
        assert entry["grasps"] == len(np.unique(grasp[mine]))
        assert entry["auc"]["value"] == pytest.approx(auc, abs=1e-12)
        wins += auc * n_pos * (mine.sum() - n_pos)
        pairs += n_pos * (mine.sum() - n_pos)
    assert r["auc_within_part"]["value"] == pytest.approx(wins / pairs, abs=1e-12)
    assert r["grasps"] == sum(e["grasps"] for e in r["per_part"]) and r["parts"] == 3
    json.dumps(r)  # plain JSON values


def test_within_part_auc_ignores_offsets_between_parts():
    """Two parts whose scores differ by 0.5, success = the upper half of each part's ranking:
    inside a part the score separates perfectly, pooled the low part's successes rank below
    the high part's failures (3 of 4 kinds of pair concordant)."""
    low = np.linspace(0.1, 0.4, 20)
    score = np.r_[low, low + 0.5]
    outcome = np.r_[low > 0.25, low > 0.25]
    part = np.repeat(["high", "low"][::-1], 20)
    r = _report(score, outcome, part, np.arange(40), resamples=50, draws=50)
    assert r["auc_within_part"]["value"] == 1.0
    assert [e["auc"]["value"] for e in r["per_part"]] == [1.0, 1.0]
    assert r["auc"]["value"] == pytest.approx(0.75)
    assert r["auc_within_part"]["lo"] == 1.0  # every resample separates perfectly too


def test_undefined_statistics_are_none():
    score = [0.2, 0.4, 0.6, 0.8, 0.3, 0.7]
    outcome = [1, 1, 1, 1, 0, 1]  # part p: all lifted, no AUC
    part = ["p"] * 4 + ["q"] * 2
    r = _report(score, outcome, part, range(6), resamples=30, draws=30)
    p, q = r["per_part"]
    assert p["auc"]["value"] is None and p["auc"]["lo"] is None and p["auc"]["hi"] is None
    assert p["auc"]["ceiling"]["mean"] is not None  # Bernoulli draws do give both classes
    assert q["auc"]["value"] == 1.0
    constant = _report([0.5] * 4, [1, 1, 1, 1], ["p"] * 4, range(4), resamples=5, draws=5)
    assert constant["spearman"]["value"] is None and constant["auc"]["value"] is None
    empty = _report([], [], [], [], resamples=5, draws=5)
    assert empty["trials"] == 0 and empty["auc"]["value"] is None
    assert empty["spearman"]["ceiling"]["mean"] is None
    json.dumps(empty)


def test_spearman_of_identical_and_reversed_rankings():
    p_f = np.array([0.1, 0.3, 0.5, 0.7, 0.9])
    successes = np.arange(5)  # 0..4 of 4: the rates rank as P_F does
    score = np.repeat(p_f, 4)
    outcome = np.concatenate([np.arange(4) < k for k in successes])
    grasp = np.repeat(np.arange(5), 4)
    up = _report(score, outcome, ["p"] * 20, grasp, resamples=50, draws=5)
    assert up["spearman"]["value"] == pytest.approx(1.0, abs=1e-12)
    # a resample of two or more distinct grasps still ranks them alike
    assert up["spearman"]["lo"] == pytest.approx(1.0, abs=1e-12) == up["spearman"]["hi"]
    down = _report(score[::-1].copy(), outcome, ["p"] * 20, grasp, resamples=5, draws=5)
    assert down["spearman"]["value"] == pytest.approx(-1.0, abs=1e-12)
    # Brier on rates and on trials, by hand: rates 0, .25, .5, .75, 1 against P_F
    rates = successes / 4
    assert up["brier_rates"]["value"] == pytest.approx(np.mean((p_f - rates) ** 2))
    assert up["brier_trials"]["value"] == pytest.approx(brier(score, outcome))


def test_spearman_matches_scipy_on_random_grasps():
    rng = np.random.default_rng(8)
    p_f = rng.integers(0, 10, 60) / 10.0  # ties in P_F
    score, outcome, part, grasp = _repeats(p_f, 3, rng.integers(0, 2, 60), seed=9)
    rates = np.bincount(grasp, weights=outcome) / 3  # ties in the rates
    r = _report(score, outcome, part, grasp, resamples=10, draws=10)
    assert r["spearman"]["value"] == pytest.approx(spearmanr(p_f, rates).statistic, abs=1e-12)


def test_resample_weights_equal_the_duplicated_set():
    """The bootstrap's weighted statistics are those of the resample written out: each grasp's
    trials repeated as often as the grasp was drawn."""
    rng = np.random.default_rng(11)
    score, outcome, part, grasp = _repeats(rng.random(12).round(1), 3,
                                           np.repeat([0, 1], 6), seed=12)
    cells = _Cells.of(score, outcome, part, grasp)
    w = rng.integers(0, 3, (4, 12)).astype(float)
    w[:, [0, 6]] = 1  # each part keeps a grasp
    got = _observed(cells, w, True)
    for row in range(4):
        times = w[row, grasp].astype(int)  # how often each trial's grasp was drawn
        take = np.repeat(np.arange(len(score)), times)
        copy = np.concatenate([np.arange(t) for t in times])  # a copy is a grasp of its own
        want = _report(score[take], outcome[take], part[take], grasp[take] * 10 + copy,
                       resamples=1, draws=1)
        for key in ("auc", "auc_within_part", "spearman", "brier_trials", "brier_rates"):
            value, expected = got[key][row], want[key]["value"]
            assert (expected is None and np.isnan(value)) or value == pytest.approx(expected,
                                                                                   abs=1e-12)


def test_cluster_bootstrap_contains_the_estimate_and_narrows_with_grasps():
    few = _report(*_repeats(np.linspace(0.05, 0.95, 40), 5, seed=2), resamples=400, draws=10)
    many = _report(*_repeats(np.linspace(0.05, 0.95, 400), 5, seed=2), resamples=400, draws=10)
    for r in (few, many):
        for key in ("auc", "auc_within_part", "spearman", "brier_trials", "brier_rates"):
            assert r[key]["lo"] <= r[key]["value"] <= r[key]["hi"], key
    width = {key: (few[key]["hi"] - few[key]["lo"], many[key]["hi"] - many[key]["lo"])
             for key in ("auc", "spearman", "brier_trials")}
    for key, (wide, narrow) in width.items():
        assert narrow < 0.6 * wide, key  # about 1 / sqrt(10) for ten times the grasps


def test_cluster_bootstrap_resamples_grasps_not_trials():
    """Trials that repeat a grasp's outcome exactly add no information: the cluster bootstrap
    gives the same interval with each trial written once or five times (a bootstrap over
    trials would narrow it by about sqrt(5))."""
    rng = np.random.default_rng(4)
    p_f = rng.random(50)
    once = rng.random(50) < p_f
    one = _report(p_f, once, np.zeros(50), np.arange(50), resamples=200, draws=1)
    five = _report(np.repeat(p_f, 5), np.repeat(once, 5), np.zeros(250),
                   np.repeat(np.arange(50), 5), resamples=200, draws=1)
    for key in ("auc", "spearman", "brier_trials"):
        assert (five[key]["lo"], five[key]["hi"]) == pytest.approx((one[key]["lo"],
                                                                    one[key]["hi"]), abs=1e-12)


def test_report_is_deterministic_for_a_seed():
    data = _repeats(np.linspace(0.1, 0.9, 30), 3, np.repeat([0, 1, 2], 10), seed=3)
    first = json.dumps(_report(*data, seed=7, resamples=150, draws=150))
    assert json.dumps(_report(*data, seed=7, resamples=150, draws=150)) == first
    assert json.dumps(_report(*data, seed=8, resamples=150, draws=150)) != first


def _expected_pair_auc(p_f):
    """The perfect predictor's AUC as a ratio of expectations over one trial per grasp:
    sum over ordered pairs i != j with p_i > p_j of p_i (1 - p_j) (ties 1/2), over the sum of
    p_i (1 - p_j) over all pairs i != j."""
    p = np.asarray(p_f)
    weight = p[:, None] * (1 - p[None, :])
    np.fill_diagonal(weight, 0.0)
    order = np.sign(p[:, None] - p[None, :]) / 2 + 0.5
    return float((weight * order).sum() / weight.sum())


@pytest.mark.parametrize("lo, hi", [(0.44, 0.60), (0.0, 1.0), (0.72, 0.88)])
def test_ceiling_matches_the_expected_pair_count(lo, hi):
    p_f = np.linspace(lo, hi, 400)
    r = _report(*_repeats(p_f, 1), resamples=1, draws=400)
    assert r["auc"]["ceiling"]["mean"] == pytest.approx(_expected_pair_auc(p_f), abs=0.01)
    assert r["auc"]["ceiling"]["lo"] < r["auc"]["ceiling"]["mean"] < r["auc"]["ceiling"]["hi"]


def test_ceiling_of_a_narrow_top_20_and_of_a_stratified_set():
    """The issue's numbers: top-20 P_F spread 0.44-0.60 caps a perfect predictor near 0.55 with
    a wide range; over P_F stratified on [0, 1] the cap is 5/6 (the integral of
    p (1 - q) over p > q, over 1/4)."""
    narrow = _report(*_repeats(np.linspace(0.44, 0.60, 20), 1), resamples=1, draws=2000)
    ceiling = narrow["auc"]["ceiling"]
    assert 0.54 <= ceiling["mean"] <= 0.61
    assert ceiling["lo"] < 0.4 and ceiling["hi"] > 0.7
    strata = np.repeat(np.arange(10) / 10 + 0.05, 10)  # 10 grasps in each P_F bin
    wide = _report(*_repeats(strata, 5), resamples=1, draws=1000)
    assert wide["auc"]["ceiling"]["mean"] == pytest.approx(5 / 6, abs=0.015)
    assert wide["spearman"]["ceiling"]["mean"] > 0.7


def test_ceiling_within_part_stays_at_the_parts_spread():
    """Three parts with narrow, offset P_F ranges (the issue's flange, valve_body, gello): pooled
    the ceiling rises with the offsets, within part it stays that of a narrow spread."""
    spans = [(0.44, 0.60), (0.72, 0.88), (0.84, 0.96)]
    p_f = np.concatenate([np.linspace(a, b, 40) for a, b in spans])
    r = _report(*_repeats(p_f, 5, np.repeat([0, 1, 2], 40)), resamples=1, draws=500)
    pooled, within = r["auc"]["ceiling"]["mean"], r["auc_within_part"]["ceiling"]["mean"]
    assert pooled > within + 0.03
    assert 0.53 < within < 0.62
    parts = [e["auc"]["ceiling"]["mean"] for e in r["per_part"]]
    expected = [_expected_pair_auc(np.linspace(a, b, 40)) for a, b in spans]
    assert parts == pytest.approx(expected, abs=0.02)


def test_ranking_only_scores_skip_the_probability_statistics():
    epsilon = np.array([0.5, 2.0, 3.5, 1.0, 4.0])  # a quality in N m, not a probability
    outcome = [0, 1, 1, 0, 1]
    r = _report(epsilon, outcome, ["p"] * 5, range(5), probability=False, resamples=20)
    assert r["auc"]["value"] == 1.0 and "ceiling" not in r["auc"]
    assert "brier_trials" not in r and "reliability" not in r and r["draws"] is None
    with pytest.raises(ValueError):
        _report(epsilon, outcome, ["p"] * 5, range(5))
    with pytest.raises(ValueError):
        _report([0.5, 0.5], [1, 0], ["p"], [0, 1])  # one part label for two trials
    with pytest.raises(ValueError):
        _report([0.5], [1], ["p"], [0], resamples=0)


# ----------------------------------------------------------------------------- stratified set


def test_stratified_selection_takes_every_bin_and_at_most_the_size():
    rng = np.random.default_rng(0)
    p_f = np.r_[rng.uniform(0.0, 0.1, 30), rng.uniform(0.3, 0.4, 3), rng.uniform(0.6, 0.7, 12),
                [1.0, 1.0]]
    ids = np.arange(100, 100 + len(p_f))[::-1]  # ids in their own order, not P_F's
    chosen = stratified_selection(ids, p_f, 5, np.random.default_rng(1))
    index = {int(i): k for k, i in enumerate(ids)}
    bins = np.minimum((p_f * 10).astype(int), 9)
    per_bin = np.bincount(bins[[index[c] for c in chosen]], minlength=10)
    assert per_bin.tolist() == [5, 0, 0, 3, 0, 0, 5, 0, 0, 2]
    assert chosen == [int(i) for i in ids if i in set(chosen)]  # in the input's order
    assert all(isinstance(c, int) for c in chosen)
    assert stratified_selection(ids, p_f, 5, np.random.default_rng(1)) == chosen
    assert stratified_selection(ids, p_f, 5, np.random.default_rng(2)) != chosen
    assert sorted(stratified_selection(ids, p_f, 50, np.random.default_rng(3))) == sorted(
        ids.tolist())
    assert stratified_selection(["a", "b"], [0.5, 0.55], 1, np.random.default_rng(0)) in (
        ["a"], ["b"])


def test_stratified_selection_is_uniform_inside_a_bin():
    p_f = np.linspace(0.5, 0.59, 10)  # one bin of 10 grasps, 3 drawn
    counts = np.zeros(10)
    for seed in range(600):
        counts[stratified_selection(np.arange(10), p_f, 3, np.random.default_rng(seed))] += 1
    assert counts.sum() == 1800
    assert np.abs(counts / 600 - 0.3).max() < 0.08  # each grasp about 3 / 10 of the time


def test_stratified_selection_rejects_bad_input():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError):
        stratified_selection([1, 2], [0.5], 3, rng)
    with pytest.raises(ValueError):
        stratified_selection([1, 1], [0.5, 0.6], 3, rng)
    with pytest.raises(ValueError):
        stratified_selection([1, 2], [0.5, 1.5], 3, rng)
    with pytest.raises(ValueError):
        stratified_selection([1, 2], [0.5, 0.6], 0, rng)
    with pytest.raises(ValueError):
        stratified_selection([1, 2], [0.5, 0.6], 1, rng, bins=[0.0, 1.0, 0.5])
