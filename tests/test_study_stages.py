"""``study/stages``: the control score files, the commands a stage runs and its typed summaries (no subprocess)."""

from __future__ import annotations

import json
import random
from dataclasses import replace

import numpy as np
import pytest

from prismatic_cab.eval.core.e1 import calibrate_and_evaluate
from prismatic_cab.eval.core.results import E1Results
from prismatic_cab.eval.core.scores_io import ScoreFileError, ScoreRecord, read_scores, write_scores
from prismatic_cab.study import report, stages
from prismatic_cab.study.presets import get_preset
from prismatic_cab.study.runner import StageError
from prismatic_cab.study.stages import SelectionChoice, SettingScore, TrainRun, write_control_scores

LENGTHS = {"e0": 4, "e1": 6, "e2": 5}


def source(tmp_path):
    recs = [ScoreRecord(m, e, "mine:oak_log", 1, np.arange(n, dtype=float) + 10 * k)
            for k, m in enumerate(("cab/full", "binary")) for e, n in LENGTHS.items()]
    return write_scores(tmp_path / "scores.jsonl", recs), recs


def test_control_scores_add_a_constant_and_shuffled_streams_of_each_episodes_length(tmp_path):
    src, recs = source(tmp_path)
    assert write_control_scores(src, tmp_path / "ctrl.jsonl", seed=3) == {"methods": 2, "controls": 3}
    out = read_scores(tmp_path / "ctrl.jsonl")   # a valid score file (scores_io's own writer and checks)
    assert [(r.method, r.episode) for r in out[:6]] == [(r.method, r.episode) for r in recs]
    constant = out[6:9]
    assert [r.method for r in constant] == ["control/constant"] * 3
    assert all(np.array_equal(r.scores, np.ones(LENGTHS[r.episode])) for r in constant)
    rng = random.Random(3)
    for k, method in enumerate(("cab/full", "binary")):
        order = list(range(3))
        rng.shuffle(order)
        shuffled = out[9 + 3 * k:12 + 3 * k]
        assert [r.method for r in shuffled] == [f"{method}/shuffled"] * 3
        for r, j in zip(shuffled, order):
            donor = recs[3 * k + j].scores
            n = LENGTHS[r.episode]
            want = donor[:n] if len(donor) >= n else np.concatenate([donor, [donor[-1]] * (n - len(donor))])
            np.testing.assert_array_equal(r.scores, want)   # the donor's scores, cut or padded with its last


def test_control_scores_refuse_a_bad_source_line_naming_it(tmp_path):
    src, _ = source(tmp_path)
    src.write_text(src.read_text() + '{"method": "x"}\n')
    with pytest.raises(ScoreFileError, match=r"scores\.jsonl:7: missing field"):
        write_control_scores(src, tmp_path / "ctrl.jsonl", seed=0)
    assert not (tmp_path / "ctrl.jsonl").exists()


def test_e2_command_switches_by_the_study_rule_only_under_cd(tmp_path):
    p = get_preset("smoke")
    fs = stages.e2_command(tmp_path, p, "e2", ("cab",), ["a+b"], 2, "[fs]")
    assert "--calibration" not in fs and fs[fs.index("--exports") + 1] == f"[{tmp_path / 'exports' / 'cab'}]"
    cd = stages.e2_command(tmp_path, p, "e2x", ("cab", "binary"), ["a+b"], 2, "[fs, cd]",
                           calibration=tmp_path / "c.json")
    assert cd[cd.index("--calibration") + 1] == str(tmp_path / "c.json")
    assert cd[cd.index("--out") + 1] == str(tmp_path / "e2x") and cd[cd.index("--names") + 1] == "[cab, binary]"
    assert cd[cd.index("--horizon") + 1] == str(p.e2_horizon)


def test_train_command_resumes_only_from_a_checkpoint(tmp_path):
    p = get_preset("smoke")
    cmd = stages._train_cmd(p, "cab", tmp_path / "run", tmp_path / "data" / "shards", ("--x", "1"))
    assert cmd[-2:] == ["--overwrite", "true"] and cmd[cmd.index("--max_steps") + 1] == str(p.max_steps)
    assert cmd[cmd.index("--dev_shards") + 1] == str(tmp_path / "data" / "dev_shards")
    (tmp_path / "run" / "checkpoints" / "latest").mkdir(parents=True)
    cmd = stages._train_cmd(p, "cab", tmp_path / "run", tmp_path / "data" / "shards", ("--x", "1"))
    assert cmd[-4:] == ["--x", "1", "--resume", "true"]


def test_train_runs_and_the_selection_round_trip(tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / ".done").write_text(json.dumps({"summary": {"step": 10, "wall_seconds": 2.5,
                                                           "last": {"loss": 0.5, "samples_per_s": 30.0}}}))
    run = TrainRun.of(run_dir)
    assert (run.step, run.loss, run.bpt_accuracy, run.metrics) == (10, 0.5, None, str(run_dir / "metrics.jsonl"))
    assert TrainRun.from_json(run.to_json(), "run") == run
    score = SettingScore(0.3, [0.2, 0.4], 0.7, 0.5, [0.4, 0.6], 0.6, [0.5, 0.7], 0.55, None)
    choice = SelectionChoice("lr_low", ["--lr", "1e-4"], "cab", "step AP", 0.4, 0.1, {"lr_low": score},
                             {"lr_low": run.to_json()})
    data = json.loads(json.dumps(choice.to_json()))
    assert list(data) == list(SelectionChoice.FIELDS) and list(data["f1"]["lr_low"]) == list(SettingScore.FIELDS)
    assert SelectionChoice.from_json(data, "choice.json") == choice
    del data["f1"]["lr_low"]["dev_f1"]
    with pytest.raises(StageError, match=r"choice\.json: f1\.lr_low: missing field 'dev_f1'"):
        SelectionChoice.from_json(data, "choice.json")


def selection_records(split, seed):
    """Two settings' full readouts on one bank: ``sharp`` peaks at t*, ``vague`` only drifts up after it."""
    rng = np.random.default_rng(seed)
    out = []
    for task in ("craft:stick", "mine:oak_log"):
        for i in range(8):
            t_star = int(rng.integers(20, 60)) if i % 4 else None
            noise = rng.random(100)
            sharp, vague = noise * 0.5, noise.copy()
            if t_star is not None:
                sharp[t_star - 3:t_star + 4] += 2.0
                vague[t_star:] += 0.3
            ep = f"{split}-{task}-{i}"
            out += [ScoreRecord("vague/full", ep, task, t_star, vague), ScoreRecord("sharp/full", ep, task, t_star,
                                                                                     sharp)]
    return out


def test_the_selection_reports_whether_its_bank_decides_the_pick():
    """The chosen setting's paired AP difference to the first one: signed as chosen - first, its CI decides."""
    _, res = calibrate_and_evaluate(selection_records("dev", 0), selection_records("test", 1), "unused",
                                    bootstrap=300, seed=0)
    results = E1Results.from_json(res, "results")
    first, best = SettingScore.of(results, "vague", "vague"), SettingScore.of(results, "sharp", "vague")
    assert first.step_ap_minus_first is None
    d = best.step_ap_minus_first
    assert d["diff"] == pytest.approx(best.step_ap - first.step_ap) and d["diff"] > 0.1
    assert d["ci"][0] <= d["diff"] <= d["ci"][1] and best.decided_against_first()
    choice = SelectionChoice("sharp", [], "cab_when", "step AP", 0.8, 0.1, {"vague": first, "sharp": best}, {})
    assert report.selection_verdict(choice, "vague").startswith("Decided: sharp's")
    tie = replace(best, step_ap_minus_first={"diff": 0.01, "ci": [-0.02, 0.05]})
    assert tie.decided_against_first() is False
    assert replace(best, step_ap_minus_first={"diff": -0.1, "ci": [-0.2, -0.05]}).decided_against_first()
    choice = replace(choice, f1={"vague": first, "sharp": tie})
    assert "Not decided" in report.selection_verdict(choice, "vague") and "+1.0 [-2.0, +5.0]" in \
        report.selection_verdict(choice, "vague")
    with pytest.raises(StageError, match="E1 reference is 'vague/full', expected the first setting's sharp/full"):
        SettingScore.of(results, "vague", "sharp")


def test_chosen_setting_reads_the_select_stage_choice(tmp_path):
    p = get_preset("smoke")
    with pytest.raises(StageError, match="select stage must finish"):
        stages.chosen_setting(tmp_path, p)
    name, overrides = p.sweep[0]
    (tmp_path / "select").mkdir()
    choice = SelectionChoice(name, list(overrides), "cab", "step AP", 0.4, 0.1, {}, {})
    (tmp_path / "select" / "choice.json").write_text(json.dumps(choice.to_json()))
    assert stages.chosen_setting(tmp_path, p) == (name, overrides)


def test_bank_summary_is_in_split_order_whichever_build_finished_first(tmp_path, monkeypatch):
    rates = {"episodes": 4, "event_rates": {"mine": {"events": 1, "episodes": 2, "event_rate": 0.5}}}
    monkeypatch.setattr(stages, "run_commands", lambda *a, **k: {"test": rates, "dev": rates})   # test done first
    _, summary = stages.stage_banks(tmp_path, get_preset("smoke"))
    assert list(summary) == ["dev", "test"] and summary["dev"]["episodes"] == 4


def test_a_data_stage_stopped_at_its_shards_does_not_record_again(tmp_path, monkeypatch):
    ran = []

    def fake_run(stage, out, named, parallel, on_done=None):
        (name, cmd), = named
        ran.append(name)
        if name == "shards" and ran.count("shards") == 1:
            raise StageError("stopped")                      # the study killed while it builds shards
        return {name: {"episodes": 3, "events": 1}}

    monkeypatch.setattr(stages, "run_commands", fake_run)
    p = get_preset("smoke")
    with pytest.raises(StageError, match="stopped"):
        stages.stage_data(tmp_path, p)
    assert ran == ["recordings", "shards"]
    cmds, summary = stages.stage_data(tmp_path, p)
    assert ran[2:] == ["shards", "dev_recordings", "dev_shards"]          # the recordings not again
    assert summary["recordings"] == {"episodes": 3, "events": 1} and len(cmds) == 4
    stages.stage_data(tmp_path, p)                          # every command marked: nothing runs
    assert len(ran) == 5
    marker = tmp_path / "data" / "recordings.done"          # a marker of another command is refused, not reused
    saved = json.loads(marker.read_text())
    marker.write_text(json.dumps({**saved, "command": saved["command"] + ["--noise", "0.9"]}))
    with pytest.raises(StageError, match="recordings.done: holds the result of another command"):
        stages.stage_data(tmp_path, p)


@pytest.mark.parametrize("preset", ["full", "learn", "smoke"])
def test_every_training_and_shard_command_of_a_preset_parses(tmp_path, preset):
    """Each sweep setting's training command, the trainings' shared overrides and the shard build's flags parse into
    valid configs -- a mistyped override (a backbone id, a data flag) fails here, not an hour into a study."""
    from prismatic_cab.conf import parse_cli
    from prismatic_cab.conf.data import BuildShardsConfig
    from prismatic_cab.conf.training import TrainConfig
    from prismatic_cab.data.frame_history import history_span

    p = get_preset(preset)
    shards = parse_cli(BuildShardsConfig, ["--input", "rec", "--output", "out", *p.shards_extra])
    backbones, histories = set(), set()
    for name, overrides in p.sweep:
        cmd = stages._train_cmd(p, stages.SWEEP_METHOD, tmp_path / name, tmp_path / "shards", overrides)
        cfg = parse_cli(TrainConfig, cmd[cmd.index("--config_path"):])
        backbones.add(cfg.model.backbone.backbone_id)
        histories.add((cfg.model.num_frames, cfg.model.frame_spacing))
        # every setting's frame history fits the shards' stored context (the loader refuses shorter shards)
        assert history_span(cfg.model.num_frames, cfg.model.frame_spacing) <= shards.crop.context_frames, name
        if preset == "full":
            assert cfg.data.task_balance and not cfg.data.post_event_actions
    if preset == "full":
        assert backbones == {"paligemma-tiny-wide"}
        assert histories == {(1, 1), (2, 20)}   # the select stage decides one frame against the spaced pair
        assert shards.frame_layout == "fovea"


def test_a_methods_own_overrides_reach_its_training_only_and_yield_to_the_setting_and_ablation_rows(tmp_path):
    """``full`` trains cab (How-ON) with scheduled sampling and no other method; an ablation row's override of the
    same field (the ``ablations`` preset's teacher-forced row) comes after it and wins."""
    from prismatic_cab.conf import parse_cli
    from prismatic_cab.conf.training import TrainConfig

    def parsed(p, method, overrides=()):
        cmd = stages._train_cmd(p, method, tmp_path / method, tmp_path / "shards", overrides)
        return parse_cli(TrainConfig, cmd[cmd.index("--config_path"):]).model.completion.scheduled_sampling
    full = get_preset("full")
    winner = dict(full.sweep)["wide_fs20"]
    assert parsed(full, "cab", winner) == 0.5
    assert parsed(full, "cab_when", winner) == 0.0
    for m in ("binary", "hazard", "progress", "signed_distance"):    # their heads have no BPT inputs to sample
        cmd = stages._train_cmd(full, m, tmp_path / m, tmp_path / "shards", winner)
        assert "--model.completion.scheduled_sampling" not in cmd
        parse_cli(TrainConfig, cmd[cmd.index("--config_path"):])
    rows = dict(get_preset("ablations").ablations)
    assert parsed(full, "cab", (*winner, *rows["teacher_forced"])) == 0.0
    assert parsed(full, "cab", (*winner, *rows["K40"])) == 0.5    # the other rows keep the main run's sampling


@pytest.mark.parametrize("entry, message", [
    (("cab_when", ("--x", "1")), "the sweep method cab_when"),
    (("nope", ("--x", "1")), "distinct methods of"),
    (("cab", ("--x",)), "'--field', 'value' pairs"),
])
def test_a_preset_refuses_method_overrides_it_cannot_apply(entry, message):
    with pytest.raises(ValueError, match=f"method_train_extra: expected .*{message}"):
        replace(get_preset("smoke"), method_train_extra=(entry,))
