"""eval/core/step_regions.py: window steps ranked against early / late / no-event steps separately."""

from __future__ import annotations

import numpy as np
import pytest

from prismatic_cab.eval.core.step_regions import late_by_distance, region_summary, step_regions


def test_regions_follow_the_e1_window_and_are_clipped_to_the_episode():
    r = step_regions(200, 50)
    assert (r[:30] == 1).all() and (r[30:71] == 0).all() and (r[71:] == 2).all()
    assert (step_regions(40, 5)[:26] == 0).all() and (step_regions(40, 5)[26:] == 2).all()
    assert (step_regions(10, None) == 3).all()


def test_each_negative_region_gets_its_own_auroc_and_mean():
    event = np.concatenate([np.zeros(30), np.ones(41), np.full(129, 2.0)])      # t* = 50, length 200
    eventless = np.ones(100)                                                    # ties with the window
    out = region_summary([event, eventless], [50, None])
    assert {k: out[k]["steps"] for k in ("window", "early", "late", "no_event")} == \
        {"window": 41, "early": 30, "late": 129, "no_event": 100}
    assert out["auroc_vs_early"] == 1.0 and out["auroc_vs_late"] == 0.0 and out["auroc_vs_no_event"] == 0.5
    assert out["late"]["mean_score"] == pytest.approx(2.0) and out["window"]["mean_score"] == pytest.approx(1.0)


def test_late_steps_are_ranked_by_their_distance_to_t_star():
    """Window 1.0; late steps 2.0 up to t* + 80, 0.0 after: only the first bin outranks the window."""
    t_star, length = 50, 400
    scores = np.ones(length)
    scores[t_star + 21:t_star + 81] = 2.0
    scores[t_star + 81:] = 0.0
    out = late_by_distance([scores, np.full(50, 5.0)], [t_star, None], edges=(80, 200))
    assert list(out) == ["20-80", "80-200", "200-end"]
    assert [out[k]["steps"] for k in out] == [60, 120, length - t_star - 201]
    assert [out[k]["auroc_vs_window"] for k in out] == [0.0, 1.0, 1.0]   # the no-event stream is in no bin
    assert out["20-80"]["mean_score"] == pytest.approx(2.0)
    second = np.zeros(length)                                   # a second event episode: its window at 3.0
    second[t_star - 20:t_star + 21] = 3.0
    both = late_by_distance([scores, second], [t_star, t_star], edges=(80, 200))
    assert both["20-80"]["steps"] == 120 and both["20-80"]["auroc_vs_window"] == 0.75   # both windows ranked
    assert late_by_distance([np.ones(60)], [50], edges=(80,))["80-end"]["auroc_vs_window"] is None
    with pytest.raises(ValueError, match="increasing distances above the window's 20"):
        late_by_distance([scores], [t_star], edges=(10, 80))


def test_undefined_without_window_steps():
    out = region_summary([np.ones(20)], [None])
    assert out["window"]["steps"] == 0 and out["auroc_vs_no_event"] is None and out["window"]["mean_score"] is None
    with pytest.raises(ValueError, match="2 score streams but 1"):
        region_summary([np.ones(3), np.ones(3)], [None])


def test_score_regions_by_task_gives_each_task_its_own_ranking(tmp_path, capsys):
    """One task's window stands out at its own scale, the other's not at all: pooled they blur, by task they don't."""
    import importlib.util
    import json

    from prismatic_cab.eval.core.scores_io import ScoreRecord, write_scores
    spec = importlib.util.spec_from_file_location("score_regions", "vla_scripts/score_regions.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    seen = np.zeros(200)
    seen[30:71] = 1.0                  # craft: window (t* 50, |t - t*| <= 20) above every other step
    flat = np.full(200, 5.0)           # mine: one value everywhere, above craft's window
    path = write_scores(tmp_path / "s.jsonl", [ScoreRecord("m", "e0", "craft:stick", 50, seen),
                                               ScoreRecord("m", "e1", "mine:oak_log", 50, flat)])
    out = script.main(["--scores", str(path), "--by_task", "true"])
    assert out["m|craft:stick"]["step_auroc"] == 1.0 and out["m|mine:oak_log"]["step_auroc"] == 0.5
    # pooled: window vs late pairs win 1 (craft vs craft), lose 0 (craft vs mine), win 1, tie 0.5 (mine vs mine)
    assert out["m"]["auroc_vs_late"] == pytest.approx(0.625)
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert [x.get("task") for x in lines] == [None, "craft:stick", "mine:oak_log"]
    assert "step_auroc" not in script.main(["--scores", str(path)])["m"]   # off by default: one line per method


def test_no_event_steps_are_split_by_their_source():
    """Window steps (score 1) rank against each source's no-event steps on its own: above one, below the other."""
    from prismatic_cab.eval.core.step_regions import no_event_by_source
    event = np.concatenate([np.zeros(30), np.ones(41), np.zeros(129)])         # t* = 50, length 200
    quiet, loud = np.zeros(100), np.full(100, 2.0)
    out = no_event_by_source([event, quiet, loud, quiet], [50, None, None, None], ["a", "expert/mine", "export/craft",
                                                                                  "expert/mine"])
    assert set(out) == {"expert/mine", "export/craft"}          # an event episode's source has no no-event steps
    assert out["expert/mine"] == {"episodes": 2, "steps": 200, "mean_score": 0.0, "auroc_vs_window": 1.0}
    assert out["export/craft"]["auroc_vs_window"] == 0.0 and out["export/craft"]["mean_score"] == 2.0
    with pytest.raises(ValueError, match="2 score streams, 2 t\\* values and 1 sources"):
        no_event_by_source([quiet, quiet], [None, None], ["a"])


def test_score_regions_reads_the_sources_from_the_bank(tmp_path):
    import importlib.util
    import json

    from prismatic_cab.eval.core.scores_io import ScoreRecord, write_scores
    spec = importlib.util.spec_from_file_location("score_regions", "vla_scripts/score_regions.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    event = np.concatenate([np.zeros(30), np.ones(41), np.zeros(129)])
    episodes = [("test/craft-stick-0000", "expert:0.1", 50, event), ("test/craft-stick-0001", "export:/x/cab", None,
                                                                     np.full(200, 2.0)),
                ("test/craft-stick-0002", "expert:0.5", None, np.zeros(200))]
    bank = tmp_path / "bank"
    bank.mkdir()
    (bank / "bank.json").write_text(json.dumps({"split": "test", "episodes": [
        {"recording": r, "task": "craft:stick", "instruction": "Craft sticks.", "seed": i, "behaviour": b,
         "t_star": t, "length": 200} for i, (r, b, t, _) in enumerate(episodes)]}))
    scores = write_scores(tmp_path / "s.jsonl", [ScoreRecord("m", r, "craft:stick", t, s) for r, _, t, s in episodes])
    out = script.main(["--scores", str(scores), "--bank", str(bank)])
    assert out["m|no_event:export/craft"]["auroc_vs_window"] == 0.0
    assert out["m|no_event:expert/craft"]["auroc_vs_window"] == 1.0
    other = write_scores(tmp_path / "o.jsonl", [ScoreRecord("m", "test/mine-oak_log-0000", "mine:oak_log", None,
                                                            np.zeros(10))])
    with pytest.raises(ValueError, match="1 scored episode\\(s\\) are not in .*mine-oak_log-0000"):
        script.main(["--scores", str(other), "--bank", str(bank)])
