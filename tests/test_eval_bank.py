"""E1 rollout banks: seed ranges, building (resume, settings refusal, export behaviours), indexing, validation."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import warnings
from collections import Counter

import numpy as np
import pytest
from conftest import tiny_config
from eval_fixtures import make_export

from prismatic_cab.actions.tokenizer import ActionTokenizer
from prismatic_cab.data.preprocess import FramePreprocessing, jpeg_roundtrip
from prismatic_cab.data.vpt import decode_frames, jsonl_to_actions, read_jsonl
from prismatic_cab.eval.closed_loop.e2 import plan_episodes
from prismatic_cab.eval.detection.bank import BANK_FILE, EPISODE_FIELDS, Bank, BankError, read_episode
from prismatic_cab.eval.detection.bank_builder import build_bank, deal_behaviours, index_recordings, plan_bank
from prismatic_cab.eval.exported.policy import EvalPolicy
from prismatic_cab.sim.seeds import SEED_RANGES, check_seed

TASKS = ["craft:oak_planks", "mine:dirt"]  # the 0.3-noise expert gets events (and one miss) within 60 steps
EXPERT = ["expert:0.3"]


pytestmark = pytest.mark.usefixtures("one_torch_thread")


# --------------------------------------------------------------------------------------------- 5
def _demo_seeds(monkeypatch, tmp_path, base_seed: int, episodes: int) -> set[int]:
    """Every seed ``make_demo_recordings`` (the training data generator) asks the testbed for."""
    from prismatic_cab.sim import demo_data

    seen = set()

    def fake_record(task, seed, out, name, full_horizon=False, view="privileged"):
        seen.add(seed)
        return {"recording": name, "task": task, "success": False, "t_star": None, "steps": 0, "events": []}

    monkeypatch.setattr(demo_data, "record_episode", fake_record)
    demo_data.make_demo_recordings(tmp_path, None, episodes, base_seed)
    return seen


def test_bank_and_e2_seeds_are_disjoint_from_each_other_and_from_training(monkeypatch, tmp_path):
    ranges = sorted(SEED_RANGES.values())
    assert all(a[1] <= b[0] for a, b in zip(ranges, ranges[1:])), "seed ranges must not overlap"
    plans = {split: {j["seed"] for s in (0, 1, 7) for j in plan_bank(split, TASKS, 30, EXPERT, s)}
             for split in ("dev", "test")}
    e2 = {s.seed for b in (0, 3) for s in plan_episodes("x", "cd", [("mine:dirt",), tuple(TASKS)], 30, b)}
    for purpose, seeds in (*plans.items(), ("e2", e2)):
        lo, hi = SEED_RANGES[purpose]
        assert seeds and all(lo <= s < hi for s in seeds), purpose
        for s in seeds:  # no evaluation seed is one the training data generator could use
            with pytest.raises(ValueError, match="outside the train seed range"):
                check_seed(s, "train")
    assert not plans["dev"] & plans["test"] and not (plans["dev"] | plans["test"]) & e2
    # the demo/training generator: every seed it uses passes check_seed(..., "train"), so none is above
    demo = _demo_seeds(monkeypatch, tmp_path, 0, 20) | _demo_seeds(monkeypatch, tmp_path, 9000, 5)
    assert demo and all(SEED_RANGES["train"][0] <= s < SEED_RANGES["train"][1] for s in demo)
    assert not demo & (plans["dev"] | plans["test"] | e2)
    with pytest.raises(ValueError, match="outside the train seed range"):  # its guard really fires
        _demo_seeds(monkeypatch, tmp_path, 10_000, 1)


def test_check_seed_refuses_seeds_outside_the_range():
    for purpose, (lo, hi) in SEED_RANGES.items():
        assert check_seed(lo, purpose) == lo and check_seed(hi - 1, purpose) == hi - 1
        for bad in (lo - 1, hi):
            with pytest.raises(ValueError, match=rf"seed {bad} is outside the {purpose} seed range"):
                check_seed(bad, purpose)
    with pytest.raises(ValueError, match="unknown seed purpose"):
        check_seed(5, "holdout")
    with pytest.raises(ValueError, match="outside the dev seed range"):  # a base seed that runs off the range
        plan_bank("dev", TASKS[:1], 1, EXPERT, seed=5000)


# --------------------------------------------------------------------------------------------- 6
def _mtimes(root):
    return {str(p.relative_to(root)): p.stat().st_mtime_ns for p in sorted(root.rglob("*")) if p.is_file()
            and p.suffix in (".json", ".mp4", ".jsonl") and p.name not in (BANK_FILE, "bank_settings.json")}


@pytest.fixture(scope="module")
def expert_bank(tmp_path_factory):
    out = tmp_path_factory.mktemp("bank") / "dev"
    err = io.StringIO()
    with warnings.catch_warnings(record=True) as caught, contextlib.redirect_stderr(err):
        warnings.simplefilter("always")
        summary = build_bank(out, "dev", TASKS, 2, EXPERT, horizon=60, progress=False)
    said = err.getvalue() + "".join(str(w.message) for w in caught)
    return out, summary, said


def test_build_bank_writes_recordings_and_bank_json(expert_bank):
    out, summary, said = expert_bank
    data = json.loads((out / BANK_FILE).read_text())
    assert data["split"] == "dev" and len(data["episodes"]) == 4
    for e in data["episodes"]:
        assert set(EPISODE_FIELDS) <= set(e)
        assert e["behaviour"] == "expert:0.3" and e["length"] == 60 and e["task"] in TASKS
        assert e["t_star"] is None or 0 <= e["t_star"] < 60
        assert (out / f"{e['recording']}.mp4").is_file() and (out / f"{e['recording']}.jsonl").is_file()
    bank = Bank.load(out)
    assert [e.recording for e in bank.episodes] == [j["recording"] for j in plan_bank("dev", TASKS, 2, EXPERT, 0)]
    assert summary["event_rates"] == bank.event_rates()
    events = {t: sum(e["t_star"] is not None for e in data["episodes"] if e["task"] == t) for t in TASKS}
    assert {t: summary["event_rates"][t]["events"] for t in TASKS} == events
    assert 0 < sum(events.values()) < 4, "the bank should hold event and no-event episodes"
    assert summary["event_rates"]["craft"]["event_rate"] == events["craft:oak_planks"] / 2
    if events["craft:oak_planks"] == 2:  # a group without no-event episodes is reported as too few
        assert "group craft has 0% no-event episodes" in said, said
    # read back, an episode is as long as bank.json says
    ep = bank.episodes[0]
    d = read_episode(bank, ep, FramePreprocessing(224, 90), ActionTokenizer())
    assert d.frames.shape == (60, 224, 224, 3) and d.button_ids.shape == d.mouse_ids.shape == (60,)
    # through the export's own preprocessing, whatever its layout: the shard builder's decode + the JPEG round trip
    fovea = FramePreprocessing(224, 90, "fovea", 224)
    mp4, jsonl = bank.paths(ep)
    acts = jsonl_to_actions(read_jsonl(jsonl)[:60], jsonl)
    built = decode_frames(mp4, fovea, limit=60, gui_open=acts.gui_open, cursor_xy=acts.cursor_xy)
    seen = read_episode(bank, ep, fovea, ActionTokenizer()).frames
    assert np.array_equal(seen, np.stack([jpeg_roundtrip(f, 90) for f in built])) and not np.array_equal(seen, d.frames)


def test_build_bank_resumes_refuses_other_settings_and_redoes_lost_episodes(expert_bank):
    out, *_ = expert_bank
    before = _mtimes(out)
    sidecars = [k for k in before if k.endswith(".episode.json")]
    assert len(sidecars) == 4
    build_bank(out, "dev", TASKS, 2, EXPERT, horizon=60, progress=False)  # nothing to do
    assert _mtimes(out) == before
    for change, field in (({"horizon": 50}, "horizon"), ({"seed": 1}, "seed"), ({"behaviours": ["expert:0.5"]},
                                                                                 "behaviour")):
        kw = {"horizon": 60, "progress": False, "behaviours": EXPERT, **change}
        with pytest.raises(ValueError, match=rf"bank_settings.json: this bank was started with other settings "
                                             rf"\({field}"):
            build_bank(out, "dev", TASKS, 2, kw.pop("behaviours"), **kw)
    lost = sidecars[1]
    record = json.loads((out / lost).read_text())
    (out / lost).unlink()
    build_bank(out, "dev", TASKS, 2, EXPERT, horizon=60, progress=False)
    after = _mtimes(out)
    assert json.loads((out / lost).read_text()) == record  # the same episode, redone
    redone = {k for k in before if before[k] != after[k]}
    stem = lost[: -len(".episode.json")]
    assert redone == {lost, f"{stem}.mp4", f"{stem}.jsonl"}
    assert len(Bank.load(out).episodes) == 4
    settings = json.loads((out / "bank_settings.json").read_text())   # a folder started before the behaviour deal
    del settings["behaviour_deal"]
    (out / "bank_settings.json").write_text(json.dumps(settings))
    with pytest.raises(ValueError, match=r"other settings \(behaviour_deal: \[None\] -> \['round_robin_v1'\]"):
        build_bank(out, "dev", TASKS, 2, EXPERT, horizon=60, progress=False)


@pytest.mark.parametrize("n_tasks, per_task, pool", [(8, 12, 12), (8, 6, 12), (2, 7, 3), (3, 1, 5), (1, 4, 1)])
def test_the_behaviours_are_dealt_as_an_equal_mixture_overall_and_within_every_task(n_tasks, per_task, pool):
    behaviours = [f"expert:{k / 10}" for k in range(pool)]
    dealt = deal_behaviours(n_tasks, per_task, behaviours, seed=0)
    assert [len(d) for d in dealt] == [per_task] * n_tasks
    overall = Counter(b for d in dealt for b in d)
    n = n_tasks * per_task
    assert all(n // pool <= overall[b] <= -(-n // pool) for b in behaviours)   # floor or ceil of N / P, each
    for d in dealt:
        within = Counter(d)
        assert all(per_task // pool <= within[b] <= -(-per_task // pool) for b in behaviours)
    assert deal_behaviours(n_tasks, per_task, behaviours, seed=0) == dealt   # a pure function of the settings
    if pool > 2:   # another seed, another order of the pool
        assert deal_behaviours(n_tasks, per_task, behaviours, seed=1) != dealt
    three = ["expert:0.1", "expert:0.3", "expert:0.5"]
    plan = plan_bank("dev", ["mine:dirt", "craft:oak_planks"], 4, three, seed=0)   # episode i plays deal[task][i]
    assert [j["behaviour"] for j in plan] == [b for d in deal_behaviours(2, 4, three, 0) for b in d]


def test_index_recordings_finds_the_events_the_bank_recorded(expert_bank, tmp_path):
    out, *_ = expert_bank
    bank = Bank.load(out)
    for e in bank.episodes:  # a plain folder of VPT recordings, no sidecars, no bank.json
        for suffix in (".mp4", ".jsonl"):
            dst = tmp_path / f"{e.recording}{suffix}"
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(out / f"{e.recording}{suffix}", dst)
    with pytest.raises(ValueError, match="exactly one task"):  # a recording is one episode (its id)
        index_recordings(tmp_path, "dev", TASKS)
    index_recordings(tmp_path, "dev", ["craft:oak_planks"])
    indexed = {e.recording: e for e in Bank.load(tmp_path).episodes}
    assert sorted(indexed) == sorted(e.recording for e in bank.episodes)
    for e in bank.episodes:
        got = indexed[e.recording]
        assert (got.task, got.length, got.behaviour) == ("craft:oak_planks", e.length, "recording")
        # the planks episodes' events are found from the stats; the dirt expert never crafts planks
        assert got.t_star == (e.t_star if e.task == "craft:oak_planks" else None)


def test_bank_of_an_export_behaviour(tmp_path):
    export = make_export(tmp_path / "pol", tiny_config("how-off"), seed=3)
    behaviour = f"export:{export}"
    out = tmp_path / "bank"
    build_bank(out, "test", ["mine:dirt"], 1, [behaviour], horizon=24, progress=False)
    bank = Bank.load(out)
    [e] = bank.episodes
    assert (e.behaviour, e.length, e.t_star, bank.split) == (behaviour, 24, None, "test")  # random: no event
    assert SEED_RANGES["test"][0] <= e.seed < SEED_RANGES["test"][1]
    policy = EvalPolicy.load(export)
    d = read_episode(bank, e, policy.preprocessing, policy.policy.action_tokenizer)
    assert d.frames.shape[0] == 24


# --------------------------------------------------------------------------------------------- 7
GOOD = {"recording": "dev/a", "task": "mine:dirt", "instruction": "Dig dirt.", "seed": 1, "behaviour": "x",
        "t_star": 3, "length": 10}


def _write(root, episodes):
    root.mkdir(parents=True, exist_ok=True)
    (root / BANK_FILE).write_text(json.dumps({"split": "dev", "episodes": episodes}))
    return root / BANK_FILE


@pytest.mark.parametrize("bad, field", [
    ({"t_star": 10}, "t_star"), ({"t_star": -1}, "t_star"), ({"t_star": "3"}, "t_star"),
    ({"task": "mine:unobtainium"}, "task"), ({"length": 0}, "length"),
])
def test_bank_load_refuses_bad_fields_naming_file_and_field(tmp_path, bad, field):
    path = _write(tmp_path / "bank", [{**GOOD, "recording": "dev/ok"}, {**GOOD, **bad}])
    with pytest.raises(BankError) as err:
        Bank.load(path.parent)
    msg = str(err.value)
    assert msg.startswith(f"{path}: episodes[1]") and field in msg and "\n" not in msg, msg


def test_bank_load_refuses_missing_file_missing_field_and_duplicates(tmp_path):
    with pytest.raises(BankError, match=rf"{tmp_path}: not a bank \(no bank.json"):
        Bank.load(tmp_path)
    path = _write(tmp_path / "dup", [GOOD, {**GOOD, "t_star": None}])
    with pytest.raises(BankError, match=rf"{path}: episodes\[1\]: recording 'dev/a' listed twice"):
        Bank.load(path.parent)
    path = _write(tmp_path / "missing", [{k: v for k, v in GOOD.items() if k != "length"}])
    with pytest.raises(BankError, match=rf"{path}: episodes\[0\]: missing field\(s\) \['length'\]"):
        Bank.load(path.parent)
    assert Bank.load(_write(tmp_path / "ok", [GOOD]).parent).episodes[0].t_star == 3


def test_banks_of_one_split_with_other_base_seeds_never_share_a_recording_name():
    """Two dev banks (the study's selection banks, seeds 1 and 2, beside its dev bank, seed 0) must be
    usable as dev and held-out dev of one E1 run, which refuses shared episode ids."""
    from prismatic_cab.eval.detection.bank_builder import plan_bank

    plans = {s: plan_bank("dev", ["mine:oak_log", "craft:stick"], 3, ["expert:0.1"], seed=s) for s in (0, 1, 2)}
    names = {s: {j["recording"] for j in plan} for s, plan in plans.items()}
    assert names[0] == {f"dev/{t}-{i:04d}" for t in ("mine-oak_log", "craft-stick") for i in range(3)}
    assert not (names[0] & names[1]) and not (names[1] & names[2]) and not (names[0] & names[2])
    assert len({j["seed"] for plan in plans.values() for j in plan}) == 9   # episode i: one seed per base seed
