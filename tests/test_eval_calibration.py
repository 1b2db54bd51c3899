"""Dev-only calibration: exact theta search, the tie-break order, the frozen calibration.json and its refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from prismatic_cab.eval.core.calibration import (
    DEFAULT_L_GRID,
    CalibrationEntry,
    CalibrationFile,
    calibrate,
    selection_order,
    validate_L_grid,
)
from prismatic_cab.eval.core.metrics import e1_summary, indicators_from_triggers
from prismatic_cab.eval.core.switching import SwitchRule, aggregate, triggers


def spike(T, at, value):
    s = np.zeros(T)
    s[at] = value
    return s


def dev_f1(scores, t_stars, rule):
    ind = indicators_from_triggers([triggers(s, rule) for s in scores], t_stars, ["mine:x"] * len(scores))
    return e1_summary(ind)


def random_dev_bank(seed, n=40, T=120):
    rng = np.random.default_rng(seed)
    scores, t_stars = [], []
    for _ in range(n):
        s = rng.random(T) * 0.3
        t_star = int(rng.integers(0, T)) if rng.random() < 0.6 else None
        if t_star is not None and rng.random() < 0.8:
            s[max(0, t_star - 3):t_star + 3] += rng.random() * 2
        if rng.random() < 0.3:
            s[int(rng.integers(0, T))] += rng.random() * 2  # a spurious spike
        scores.append(s)
        t_stars.append(t_star)
    return scores, t_stars


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_search_is_exact_against_brute_force(seed):
    scores, t_stars = random_dev_bank(seed)
    grid = (1, 4, 12)
    cal = calibrate(scores, t_stars, "full", L_grid=grid)
    chosen = dev_f1(scores, t_stars, cal.rule)
    assert chosen["f1"] == pytest.approx(cal.dev["f1"]) and chosen["tp"] == cal.dev["tp"]
    assert chosen["fp"] == cal.dev["fp"]
    T = len(scores[0])
    in_window = np.array([np.abs(np.arange(T) - t) <= 20 if t is not None else np.zeros(T, bool) for t in t_stars])
    event = np.array([t is not None for t in t_stars])
    best = 0.0
    for L in grid:  # every value S_t takes on dev (a superset of the candidates) plus midpoints, vectorised
        S = np.stack([aggregate(s, L) for s in scores])
        values = np.unique(S)
        probes = np.concatenate([values, (values[1:] + values[:-1]) / 2])
        fired = S[None] >= probes[:, None, None]                      # (probes, episodes, T)
        tp = (fired & in_window[None]).any(2)[:, event].sum(1)
        fp = fired.any(2)[:, ~event].sum(1)
        f1 = 2 * tp / np.maximum(1, 2 * tp + fp + (event.sum() - tp))
        best = max(best, float(f1.max()))
    assert cal.dev["f1"] == pytest.approx(best)  # nothing on the whole dev range does better
    assert [g["L"] for g in cal.grid] == list(grid)


def test_selection_order_keys():
    def pick(**kw):
        return int(selection_order(np.array(kw["f1"], float), np.array(kw["fc"], float), np.array(kw["L"]),
                                   np.array(kw["theta"], float))[0])
    assert pick(f1=[0.5, 0.6], fc=[0.0, 0.9], L=[1, 40], theta=[9, 1]) == 1  # F1 first
    assert pick(f1=[0.6, 0.6], fc=[0.2, 0.1], L=[1, 40], theta=[9, 1]) == 1  # then lower FC, even at larger L
    assert pick(f1=[0.6, 0.6], fc=[0.1, 0.1], L=[8, 4], theta=[9, 1]) == 1   # then smaller L, even at lower theta
    assert pick(f1=[0.6, 0.6], fc=[0.1, 0.1], L=[4, 4], theta=[1, 9]) == 1   # then larger theta
    assert pick(f1=[0.6, 0.6], fc=[np.nan, np.nan], L=[4, 2], theta=[1, 1]) == 1  # undefined FC: a tie


def tie_bank():
    """Two event episodes (window spikes 2 and 1) and no-event ones at 1.5, 1.5 and 0.

    theta = 1: TP 2, FP 2 -> F1 = 4/6; theta = 2: TP 1, FP 0, FN 1 -> F1 = 2/3: an exact F1 tie
    broken by False Completion (2/3 vs 0).
    """
    T = 60
    scores = [spike(T, 30, 2.0), spike(T, 30, 1.0), spike(T, 10, 1.5), spike(T, 50, 1.5), np.zeros(T)]
    return scores, [30, 30, None, None, None]


def test_exact_f1_tie_is_broken_by_false_completion_then_smaller_L():
    scores, t_stars = tie_bank()
    cal = calibrate(scores, t_stars, "full", L_grid=(2, 1, 4))  # isolated spikes: every L ties exactly
    assert cal.rule == SwitchRule("full", 2.0, 1)
    assert cal.dev["f1"] == 2 / 3 and cal.dev["false_completion"] == 0.0 and cal.dev["fp"] == 0
    at_one = dev_f1(scores, t_stars, SwitchRule("full", 1.0, 1))
    assert at_one["f1"] == cal.dev["f1"] and at_one["false_completion"] > 0  # the tie is real


def test_false_completion_beats_smaller_L_end_to_end():
    # L = 1 ties F1 with L = 2 only by firing on a no-event episode; L = 2 sums two halves of the event.
    T = 80
    scores = [np.r_[np.zeros(30), [1.0, 1.0], np.zeros(48)],   # event at 30: S(L=2) = 2, S(L=1) = 1
              np.r_[np.zeros(30), [1.0, 1.0], np.zeros(48)],
              spike(T, 60, 1.0)]                               # no-event: S = 1 for both L
    cal = calibrate(scores, [31, 31, None], "full", L_grid=(1, 2))
    assert cal.rule.L == 2 and cal.rule.theta == 2.0 and cal.dev["fp"] == 0


def test_calibration_window_edges_are_inclusive_at_delta_and_exclusive_beyond():
    T, t_star, D = 100, 50, 20
    at_edges = calibrate([spike(T, t_star + D, 1.0), spike(T, t_star - D, 1.0), np.zeros(T)],
                         [t_star, t_star, None], "full", L_grid=(1,))
    assert at_edges.rule.theta == 1.0 and at_edges.dev["tp"] == 2 and at_edges.dev["fp"] == 0
    beyond = calibrate([spike(T, t_star + D + 1, 1.0), spike(T, t_star - D - 1, 1.0)], [t_star, t_star], "full",
                       L_grid=(1,))
    assert beyond.rule.theta == 0.0  # a spike at t* +- (Delta + 1) is never a hit; only theta = 0 reaches the window


def test_banks_without_events_or_without_no_event_episodes_still_calibrate():
    T = 40
    only_none = calibrate([spike(T, 5, 1.0), spike(T, 6, 3.0)], [None, None], "binary", L_grid=(1,))
    assert only_none.dev["f1"] == 0.0 and only_none.rule.theta == 3.0 and only_none.dev["fp"] == 1
    only_events = calibrate([spike(T, 5, 1.0), spike(T, 20, 3.0)], [5, 20], "binary", L_grid=(1, 2))
    assert only_events.dev["f1"] == 1.0 and only_events.dev["false_completion"] is None
    assert only_events.rule == SwitchRule("binary", 1.0, 1)


def test_L_grid_validation():
    assert validate_L_grid(DEFAULT_L_GRID) == DEFAULT_L_GRID
    for bad in [(), (0,), (41,), (2, 2), (1.5,), (True,)]:
        with pytest.raises(ValueError, match="L grid"):
            validate_L_grid(bad)
    assert validate_L_grid((60,), delta=30) == (60,)


def make_file():
    cal = calibrate(*tie_bank(), "full", L_grid=(1, 2))
    f = CalibrationFile(delta=20)
    f.add(CalibrationEntry("cab/full", cal.rule, "bpt", 20, "full", cal.dev, cal.grid))
    f.add(CalibrationEntry("binary", SwitchRule("binary", 3.0, 8), "binary", None, None, {}, []))
    return f


def test_calibration_file_roundtrip_and_atomic_write(tmp_path):
    path = make_file().save(tmp_path / "calibration.json")
    loaded = CalibrationFile.load(path)
    assert loaded.rule_for("cab/full", "bpt", 20, "full") == SwitchRule("full", 2.0, 1)
    assert loaded.rule_for("binary", "binary", None) == SwitchRule("binary", 3.0, 8)
    assert loaded.entry("cab/full").dev["f1"] == 2 / 3
    assert [p.name for p in tmp_path.iterdir()] == ["calibration.json"]  # no temp file left behind
    with pytest.raises(ValueError, match="twice"):
        loaded.add(loaded.entry("binary"))


def test_rule_from_another_method_head_or_K_is_refused(tmp_path):
    path = make_file().save(tmp_path / "calibration.json")
    f = CalibrationFile.load(path)
    with pytest.raises(KeyError, match=r"calibration\.json.*'methods'.*'cab/after'"):
        f.rule_for("cab/after", "bpt", 20)
    with pytest.raises(ValueError, match=r"calibration\.json: field 'methods\.cab/full\.K' is 20 .* K = 40"):
        f.rule_for("cab/full", "bpt", 40)
    with pytest.raises(ValueError, match=r"calibration\.json: field 'methods\.binary\.head'"):
        f.rule_for("binary", "hazard", None)
    with pytest.raises(ValueError, match=r"methods\.cab/full\.readout"):
        f.rule_for("cab/full", "bpt", 20, "before")


def test_corrupt_calibration_files_name_the_field(tmp_path):
    path = make_file().save(tmp_path / "calibration.json")
    d = json.loads(path.read_text())
    d["methods"]["binary"]["rule"]["L"] = 0
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=r"calibration\.json: methods\.binary\.rule: field 'L'"):
        CalibrationFile.load(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        CalibrationFile.load(path)
    with pytest.raises(FileNotFoundError, match="dev bank"):
        CalibrationFile.load(tmp_path / "missing.json")


# ------------------------------------------------------------------------------ score files
from prismatic_cab.eval.core.scores_io import (  # noqa: E402
    ScoreFileError,
    ScoreRecord,
    append_scores,
    group_by_method,
    read_scores,
    write_scores,
)


def rec(method, episode, task="mine:oak_log", t_star=3, scores=(0.0, 1.0, 2.0, 3.0, 4.0)):
    return ScoreRecord(method, episode, task, t_star, np.asarray(scores, dtype=float))


def test_score_file_roundtrip_and_append(tmp_path):
    path = write_scores(tmp_path / "s.jsonl", [rec("a", "e0"), rec("b", "e0", t_star=None)])
    append_scores(path, [rec("a", "e1", "craft:stick", 0)])
    got = read_scores(path)
    assert [(r.method, r.episode, r.t_star) for r in got] == [("a", "e0", 3), ("b", "e0", None), ("a", "e1", 0)]
    np.testing.assert_array_equal(got[0].scores, [0, 1, 2, 3, 4])
    assert list(group_by_method(got)) == ["a", "b"] and len(group_by_method(got)["a"]) == 2


GOOD = '{"method": "a", "episode": "e0", "task": "mine:oak_log", "t_star": 1, "scores": [0.0, 1.0]}'


@pytest.mark.parametrize("bad, expect", [
    ('{"method": "a", "episode": "e1", "task": "mine:x", "t_star": 1, "scores": [0.0, 1.0', "not valid JSON"),
    ('{"method": "a", "task": "mine:x", "t_star": 1, "scores": [0.0]}', r"missing field\(s\) \['episode'\]"),
    ('{"method": "a", "episode": "e1", "task": "mine:x", "t_star": 1, "scores": [0.0, NaN]}', "not valid JSON"),
    ('{"method": "a", "episode": "e1", "task": "mine:x", "t_star": 1, "scores": [0.0, 1e999]}', r"'scores'\[1\]"),
    ('{"method": "a", "episode": "e1", "task": "mine:x", "t_star": 2, "scores": [0.0, 1.0]}',
     r"'t_star' is 2; expected a step in \[0, 2\)"),
    ('{"method": "a", "episode": "e1", "task": "mine:x", "t_star": -1, "scores": [0.0, 1.0]}', "'t_star' is -1"),
    ('{"method": "a", "episode": "e1", "task": "mine:x", "t_star": 1.5, "scores": [0.0, 1.0]}', "integer step"),
    ('{"method": "a", "episode": "e1", "task": "oak_log", "t_star": null, "scores": [0.0]}', "group:target"),
    ('{"method": "a", "episode": "e1", "task": "mining:x", "t_star": null, "scores": [0.0]}', "group in"),
    ('{"method": "a", "episode": "e1", "task": "mine:x", "t_star": null, "scores": []}', "non-empty list"),
    ('{"method": "a", "episode": "e1", "task": "mine:x", "t_star": null, "scores": [true]}', r"'scores'\[0\]"),
    (GOOD, r"duplicate \(method, episode\) = \('a', 'e0'\), first given on line 1"),
    ('[1, 2]', "expected a JSON object"),
])
def test_score_file_errors_name_file_and_line(tmp_path, bad, expect):
    path = tmp_path / "scores.jsonl"
    path.write_text(GOOD + "\n\n" + bad + "\n")
    with pytest.raises(ScoreFileError, match=rf"scores\.jsonl:3: .*{expect}"):
        read_scores(path)


# ------------------------------------------------------------------------------ E1 end to end
from prismatic_cab.eval.core.e1 import evaluate_e1, method_defaults, run_e1  # noqa: E402


def synthetic_records(split, n_per_task=6, seed=0):
    rng = np.random.default_rng(seed)
    tasks = ["craft:stick", "combat:cow", "mine:oak_log", "smelt:glass"]
    out = []
    for task in tasks:
        for i in range(n_per_task):
            T = 120
            t_star = int(rng.integers(20, 80)) if i % 3 else None
            base = rng.random(T) * 0.2
            good, bad = base.copy(), base.copy()
            if t_star is not None:
                good[t_star - 2:t_star + 3] = 3.0
                bad[t_star + 30 if task == "mine:oak_log" else t_star] = 3.0  # late on one group
            else:
                bad[50] = 3.0  # false completions
            ep = f"{split}-{task}-{i}"
            out += [ScoreRecord("cab/full", ep, task, t_star, good), ScoreRecord("binary", ep, task, t_star, bad)]
    return out


def test_run_e1_writes_results_table_and_frozen_calibration(tmp_path):
    res = run_e1(synthetic_records("dev"), synthetic_records("test", seed=1), tmp_path, bootstrap=200, seed=0)
    assert {p.name for p in tmp_path.iterdir()} == {"calibration.json", "results.json", "table.md"}
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["reference"] == "cab/full" and set(saved["methods"]) == {"cab/full", "binary"}
    cab = saved["methods"]["cab/full"]
    assert set(cab) == {"calibration", "dev", "test", "ci"}
    assert set(cab["test"]) == {"tp", "fn", "fp", "tn", "precision", "recall", "f1", "false_completion",
                                "group_f1", "r_worst", "oneshot", "step_auroc", "step_ap", "step_base_rate"}
    assert cab["test"]["f1"] == 1.0 and cab["test"]["r_worst"] == 0.0
    assert set(cab["test"]["group_f1"]) == {"craft", "combat", "mine", "smelt"}
    binary = saved["methods"]["binary"]["test"]
    assert binary["group_f1"]["mine"] < 1.0 and binary["r_worst"] > 0.0
    for lo, hi in (v for k, v in cab["ci"].items() if k != "group_f1"):
        assert 0.0 <= lo <= hi <= 1.0
    assert set(cab["ci"]) >= {"oneshot_f1", "step_auroc", "step_ap"}
    assert saved["paired"]["cab/full - binary"]["f1"]["diff"] > 0
    table = (tmp_path / "table.md").read_text()
    assert "| cab/full | **100.0 ± 0.0** |" in table and "F1 (Cr/Co/Mi/Sm)" in table and "cab/full - binary" in table
    cal = CalibrationFile.load(tmp_path / "calibration.json")
    assert cal.entry("binary").head == "binary" and cal.entry("cab/full").readout == "full"
    assert cab["calibration"] == cal.entry("cab/full").rule.to_json() == res["methods"]["cab/full"]["calibration"]
    # a second run refuses to overwrite the frozen calibration; test data is evaluated with it instead
    with pytest.raises(FileExistsError, match="frozen calibration"):
        run_e1(synthetic_records("dev"), synthetic_records("test", seed=1), tmp_path, bootstrap=10)
    again = evaluate_e1(synthetic_records("test", seed=1), tmp_path / "calibration.json", bootstrap=200, seed=0)
    assert again["methods"] == res["methods"]


def test_evaluate_e1_refuses_rules_of_another_method_or_K(tmp_path):
    run_e1(synthetic_records("dev"), synthetic_records("test", seed=1), tmp_path, bootstrap=10,
           method_info={"cab/full": {"K": 20}})
    test = synthetic_records("test", seed=1)
    with pytest.raises(ValueError, match=r"methods\.cab/full\.K' is 20 .* K = 40"):
        evaluate_e1(test, tmp_path / "calibration.json", bootstrap=10, method_info={"cab/full": {"K": 40}})
    renamed = [ScoreRecord("hazard", r.episode, r.task, r.t_star, r.scores) for r in test if r.method == "binary"]
    with pytest.raises(KeyError, match="no rule for method 'hazard'"):
        evaluate_e1(renamed, tmp_path / "calibration.json", bootstrap=10)


def test_e1_refuses_shared_or_misaligned_banks(tmp_path):
    dev = synthetic_records("dev")
    with pytest.raises(ValueError, match="share episode ids"):
        run_e1(dev, dev, tmp_path / "a", bootstrap=10)
    test = [r for r in synthetic_records("test") if not (r.method == "binary" and r.episode.endswith("-0"))]
    with pytest.raises(ValueError, match="same episodes"):
        run_e1(dev, test, tmp_path / "b", bootstrap=10)


def test_method_defaults_from_names():
    assert method_defaults("cab_tiny/after") == {"head": "bpt", "kernel": "after", "readout": "after", "K": None}
    assert method_defaults("baseline_signed-distance")["head"] == "score"
    assert method_defaults("signed-distance")["kernel"] == "signed_distance"
    assert method_defaults("runs/x/hazard")["head"] == "hazard"
    assert method_defaults("my_detector")["kernel"] == "score"


# ------------------------------------------------------------------------------ learnable readout
from prismatic_cab.eval.core.learnable_readout import LearnableReadout, fit, window_labels  # noqa: E402


def posterior_bank(seed, n=24, T=90, V=20):
    rng = np.random.default_rng(seed)
    posts, t_stars = [], []
    for i in range(n):
        t_star = int(rng.integers(0, T)) if i % 3 else None
        p = rng.dirichlet(np.ones(V), size=T)
        p[:, V - 1] += 2.0  # out of window most of the time
        if t_star is not None:
            p[max(0, t_star - 20):t_star + 21, V // 2 - 1] += 4.0  # Hit mass inside the window
        posts.append(p / p.sum(1, keepdims=True))
        t_stars.append(t_star)
    return posts, t_stars


def test_learnable_readout_separates_a_separable_case_and_is_frozen():
    posts, t_stars = posterior_bank(0)
    r = fit(posts, t_stars, steps=80, seed=0)
    test_posts, test_t = posterior_bank(1)  # fresh episodes never given to fit
    for P, t in zip(test_posts, test_t):
        s = r(P)
        assert s.shape == (len(P),) and ((0 <= s) & (s <= 1)).all()
        np.testing.assert_array_equal(s > 0.5, window_labels(len(P), t) > 0)
    assert r(test_posts[0][0]).shape == ()
    again = LearnableReadout.from_json(json.loads(json.dumps(r.to_json())))
    np.testing.assert_array_equal(again(test_posts[1]), r(test_posts[1]))
    assert r.trained_on["n_episodes"] == 24 and len(r.trained_on["fingerprint"]) == 64


def test_learnable_readout_depends_only_on_what_it_is_given():
    posts, t_stars = posterior_bank(2, n=9)
    a = fit(posts, t_stars, steps=20, seed=3)
    fit(*posterior_bank(5, n=9), steps=20, seed=3)  # fitting on other data in between changes nothing
    b = fit(posts, t_stars, steps=20, seed=3)
    np.testing.assert_array_equal(a.W1, b.W1)
    assert a.trained_on == b.trained_on
    c = fit(*posterior_bank(5, n=9), steps=20, seed=3)
    assert c.trained_on["fingerprint"] != a.trained_on["fingerprint"]
    with pytest.raises(ValueError, match="inside and outside"):
        fit([posts[0]], [None], steps=1)
    with pytest.raises(ValueError, match="input size"):
        a(np.ones((3, 7)))
    with pytest.raises(ValueError, match="shapes"):
        LearnableReadout.from_json({**a.to_json(), "hidden": 5})


def test_event_only_bank_writes_strict_json(tmp_path):
    recs = [r for r in synthetic_records("dev") if r.t_star is not None]
    test = [r for r in synthetic_records("test", seed=1) if r.t_star is not None]
    res = run_e1(recs, test, tmp_path, bootstrap=20)
    def no_nan(token):
        raise AssertionError(f"non-standard JSON constant {token}")
    saved = json.loads((tmp_path / "results.json").read_text(), parse_constant=no_nan)
    json.loads((tmp_path / "calibration.json").read_text(), parse_constant=no_nan)
    assert saved["methods"]["cab/full"]["test"]["false_completion"] is None
    assert res["methods"]["cab/full"]["ci"]["false_completion"] == [None, None]
    assert "| n/a |" in (tmp_path / "table.md").read_text()
