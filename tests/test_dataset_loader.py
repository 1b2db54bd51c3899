"""CropDataset labels and padding, corrupt samples, and the loader's world-size invariance and exact resume."""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
import torch

from prismatic_cab.completion import BPTVocab
from prismatic_cab.conf.data import BuildShardsConfig, CropConfig
from prismatic_cab.data.collate import Collator
from prismatic_cab.data.dataset import CropDataset, ShardError
from prismatic_cab.data.frame_history import history_lines, history_span
from prismatic_cab.data.loader import ShardLoader
from prismatic_cab.data.sampler import GlobalBatchSchedule, accumulation_steps
from prismatic_cab.data.shards.builder import build_shards
from prismatic_cab.data.shards.format import load_npy
from prismatic_cab.data.vpt.synthetic import SyntheticSpec, write_synthetic_recording
from prismatic_cab.models.text import ByteTokenizer

LOG = "minecraft.mine_block:minecraft.oak_log"


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    root = tmp_path_factory.mktemp("rec")
    for i in range(5):
        write_synthetic_recording(root, SyntheticSpec(f"r{i}", num_lines=60 + i, seed=i, null_every=4,
                                                      increments={LOG: [8 + 2 * i, 40]}, start_values={LOG: 1}))
    # an event close to the end of its recording: chunks run past the stored segment
    write_synthetic_recording(root, SyntheticSpec("r_end", num_lines=40, null_every=4, increments={LOG: [30]}))
    out = tmp_path_factory.mktemp("shards")
    build_shards(BuildShardsConfig(input=str(root), output=str(out), tasks=["mine:oak_log"], dev_fraction=0,
                                   test_fraction=0, recordings_per_shard=2,
                                   crop=CropConfig(pre_event=10, bpt_window=20, post_buffer=5)), progress=False)
    return out


def dataset(root, **kw):
    args = dict(split="train", tokenizer=ByteTokenizer(), num_frames=4, chunk_len=6, bpt_window=20, max_text_len=48,
                frame_size=224, seed=0)
    args.update(kw)
    return CropDataset(root, **args)


def test_examples_cover_the_crop_and_drop_null_steps_without_shifting_time(shards):
    with_null, without = dataset(shards, drop_null_actions=False), dataset(shards)
    seg = with_null.segments[0]["meta"]
    assert len(with_null) == sum(s["meta"]["decision_hi"] - s["meta"]["decision_lo"] + 1 for s in with_null.segments)
    dropped = sum(len(s["meta"]["null_decisions"]) for s in without.segments)
    assert dropped > 0 and len(without) == len(with_null) - dropped
    nulls = set(seg["null_decisions"])
    kept = {int(t) for s, t in without.examples if s == 0}
    assert kept.isdisjoint(nulls) and kept | nulls == set(range(seg["decision_lo"], seg["decision_hi"] + 1))
    # same decision step -> same targets whether or not nulls are dropped
    i = next(k for k, (s, t) in enumerate(without.examples) if s == 0)
    j = next(k for k, (s, t) in enumerate(with_null.examples) if s == 0 and t == without.examples[i][1])
    assert np.array_equal(without[i]["event_offset"], with_null[j]["event_offset"])


def test_labels_around_the_event(shards):
    ds = dataset(shards, drop_null_actions=False)
    vocab = BPTVocab(20)
    for k, (s, t) in enumerate(ds.examples):
        meta = ds.segments[s]["meta"]
        if t != meta["t_star"] - 2:
            continue
        ex = ds[k]
        assert ex["event_offset"].tolist() == [-2, -1, 0, 1, 2, 3]
        assert [vocab.name(y) for y in ex["bpt_ids"]] == ["Before[1]", "Hit", "Hit", "Hit", "After[1]", "After[1]"]
        return
    pytest.fail("no example two steps before t*")


def test_frames_are_padded_at_a_segment_start_and_steps_masked_past_its_end(shards):
    ds = dataset(shards, drop_null_actions=False)
    first = next(k for k, (s, t) in enumerate(ds.examples) if t == ds.segments[s]["meta"]["start"])
    ex = ds[first]
    assert all(np.array_equal(ex["frames"][0], ex["frames"][i]) for i in range(1, 4))
    last = next(k for k, (s, t) in enumerate(ds.examples)
                if t == ds.segments[s]["meta"]["stop"] - 2)
    assert ds[last]["step_mask"].tolist() == [True, True, False, False, False, False]


def test_paraphrase_is_a_function_of_the_seed(shards):
    a, b, c = dataset(shards, seed=1), dataset(shards, seed=1), dataset(shards, seed=2)
    texts = lambda ds: [tuple(ds[k]["text_ids"]) for k in range(0, len(ds), 7)]  # noqa: E731
    assert texts(a) == texts(b) and texts(a) != texts(c)


def test_corrupt_sample_names_shard_and_key(shards, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(shards, copy)
    ds = dataset(copy)
    seg = ds.segments[0]
    offset, size = seg["members"]["frames.jpgs"]
    with open(copy / seg["shard"], "r+b") as f:
        f.seek(offset)
        f.write(b"\0" * size)
    with pytest.raises(ShardError, match=rf"{seg['shard']}: sample {seg['key']}"):
        ds[0]
    shutil.rmtree(copy)
    shutil.copytree(shards, copy)
    index = copy / seg["shard"].replace(".tar", ".index.json")
    data = json.loads(index.read_text())
    data["samples"][0]["members"]["actions.npy"][1] += 10**6  # points past the end of the tar
    index.write_text(json.dumps(data))
    with pytest.raises(ShardError, match="truncated"):
        dataset(copy)[0]


def test_batch_geometry_is_validated():
    assert accumulation_steps(8, 2, 2) == 2
    with pytest.raises(ValueError, match="not a multiple"):
        accumulation_steps(6, 4, 1)
    with pytest.raises(ValueError, match=">= 1"):
        accumulation_steps(8, 0, 1)


def as_tuple(batch):
    return {f.name: getattr(batch, f.name) for f in fields(batch)}


def global_batches(ds, world, per_device, steps, start=0, state=None, workers=0):
    """Per step, the concatenation over micro-steps and ranks of what each rank reads."""
    loaders = [ShardLoader(ds, Collator(0), 4, per_device, seed=3, rank=r, world_size=world, num_workers=workers)
               for r in range(world)]
    if state is not None:
        for ld in loaders:
            ld.load_state_dict(state)
    out = []
    for _ in range(steps):
        parts = {}
        for ld in loaders:
            for _ in range(ld.accumulation):
                step, micro, batch = ld.next_microbatch()
                parts[(micro, ld.rank)] = batch
        keys = sorted(parts)
        out.append(torch.cat([parts[k].frames for k in keys]).flatten(1).float().sum(1).tolist() +
                   torch.cat([parts[k].event_offset for k in keys]).flatten().tolist())
    for ld in loaders:
        ld.close()
    return out, loaders[0]


def test_global_batches_do_not_depend_on_world_size_or_accumulation(shards):
    ds = dataset(shards)
    one, _ = global_batches(ds, world=1, per_device=4, steps=5)
    two, _ = global_batches(ds, world=2, per_device=1, steps=5)
    acc, _ = global_batches(ds, world=1, per_device=2, steps=5)
    assert one == two == acc
    sched = GlobalBatchSchedule(len(ds), 4, 3)
    covered = np.concatenate([sched.global_batch(k) for k in range(len(ds) // 4)])
    assert len(set(covered.tolist())) == len(covered)  # one epoch visits each example at most once


def test_exact_mid_epoch_resume_also_onto_another_world_size_and_with_workers(shards):
    ds = dataset(shards)
    full, _ = global_batches(ds, world=1, per_device=4, steps=8)
    _, first = global_batches(ds, world=1, per_device=4, steps=3)
    state = first.state_dict()
    assert state["next_step"] == 3
    same, _ = global_batches(ds, world=1, per_device=4, steps=5, state=state)
    other, _ = global_batches(ds, world=2, per_device=2, steps=5, state=state, workers=2)
    assert same == full[3:] and other == full[3:]


def test_loader_state_is_refused_mid_step_and_for_another_schedule(shards):
    ds = dataset(shards)
    ld = ShardLoader(ds, Collator(0), 4, 2, seed=3)
    ld.next_microbatch()
    with pytest.raises(RuntimeError, match="between optimizer steps"):
        ld.state_dict()
    ld.next_microbatch()
    state = ld.state_dict()
    with pytest.raises(ValueError, match="global_batch_size"):
        ShardLoader(ds, Collator(0), 8, 2, seed=3).load_state_dict(state)
    assert ld.last_wait_s >= 0


def test_collated_batch_feeds_the_policy(shards):
    from conftest import tiny_config

    from prismatic_cab.models import get_policy

    ds = dataset(shards)
    batch = Collator(0)([ds[0], ds[5]])
    assert batch.frames.dtype == torch.uint8 and batch.text_ids.dtype == torch.long
    policy = get_policy(tiny_config())
    parts = policy.loss(policy(batch), batch)
    assert torch.isfinite(parts.mean())
    assert Path(ds.root).exists()


def test_no_event_segments_cover_eventless_recordings_and_label_every_step_no_event(tmp_path):
    """crop.negatives_per_recording (issue 18's flag): a recording without any event of the built tasks becomes
    whole-recording segments, one per chosen task, whose every label is d = NO_EVENT (OW); recordings with an event
    keep only their event crops; 0 (the default) builds none."""
    from prismatic_cab.completion.targets import NO_EVENT

    table = "minecraft.craft_item:minecraft.crafting_table"
    tasks = ["mine:oak_log", "craft:crafting_table"]
    write_synthetic_recording(tmp_path / "rec", SyntheticSpec("with_event", num_lines=50, increments={LOG: [30]}))
    for i in range(2):
        write_synthetic_recording(tmp_path / "rec", SyntheticSpec(f"eventless{i}", num_lines=40 + i, seed=i,
                                                                  null_every=5, increments={table: []}))
    built = {}
    for n in (0, 1, 2):
        out = tmp_path / f"shards{n}"
        built[n] = build_shards(BuildShardsConfig(input=str(tmp_path / "rec"), output=str(out), tasks=tasks,
                                                  dev_fraction=0, test_fraction=0,
                                                  crop=CropConfig(pre_event=10, negatives_per_recording=n)),
                                progress=False)
        assert [e["recording"] for e in built[n]["events"]] == ["with_event"]
        assert sum(built[n]["counts"]["no_event_segments_per_task"].values()) == 2 * n
    ds = dataset(tmp_path / "shards2", drop_null_actions=True)
    negatives = [s for s in ds.segments if s["meta"]["t_star"] is None]
    assert sorted((s["meta"]["recording"], s["meta"]["task"]) for s in negatives) == \
        sorted((f"eventless{i}", t) for i in range(2) for t in tasks)
    vocab = BPTVocab(20)
    for s in negatives:
        m = s["meta"]
        assert (m["start"], m["stop"], m["decision_lo"], m["decision_hi"]) == (0, 40 + int(m["recording"][-1]), 0,
                                                                               m["stop"] - 1)
    seen = 0
    for i, (s, _t) in enumerate(ds.examples):
        if ds.segments[s]["meta"]["t_star"] is None:
            item = ds[i]
            assert (item["event_offset"] == NO_EVENT).all() and (item["bpt_ids"] == vocab.ow_id).all()
            seen += 1
    negative_steps = sum(m["stop"] - len(m["null_decisions"]) for m in (s["meta"] for s in negatives))
    assert seen == negative_steps > 0
    jittered = dataset(tmp_path / "shards2", t_star_jitter=5)
    i = next(i for i, (s, _) in enumerate(jittered.examples) if jittered.segments[s]["meta"]["t_star"] is None)
    assert (jittered[i]["event_offset"] == NO_EVENT).all()


def test_recorded_negative_tasks_give_a_failing_rollout_one_segment_under_its_own_instruction(tmp_path):
    """crop.negative_tasks "recorded": an eventless rollout's one "no event" segment is for the task its
    ``.episode.json`` sidecar names (not N hashed tasks); no sidecar, or a task not built -> no segment, counted."""
    import json

    from prismatic_cab.data.vpt import RecordingError

    table = "minecraft.craft_item:minecraft.crafting_table"
    tasks = ["mine:oak_log", "craft:crafting_table"]
    for i, task in enumerate(["craft:crafting_table", "mine:iron_ore", None, "mine:oak_log"]):
        name = f"rollout{i}"
        write_synthetic_recording(tmp_path / "rec", SyntheticSpec(name, num_lines=40, seed=i, increments={table: []}))
        if task is not None:
            (tmp_path / "rec" / f"{name}.episode.json").write_text(json.dumps({"task": task, "t_star": None}))
    crop = CropConfig(pre_event=10, negatives_per_recording=1, negative_tasks="recorded")
    built = build_shards(BuildShardsConfig(input=str(tmp_path / "rec"), output=str(tmp_path / "shards"), tasks=tasks,
                                           dev_fraction=0, test_fraction=0, crop=crop), progress=False)
    assert built["counts"]["no_event_segments_per_task"] == {"craft:crafting_table": 1, "mine:oak_log": 1}
    assert built["counts"]["eventless_without_recorded_task"] == 2
    segments = dataset(tmp_path / "shards").segments
    assert sorted((s["meta"]["recording"], s["meta"]["task"]) for s in segments) == \
        [("rollout0", "craft:crafting_table"), ("rollout3", "mine:oak_log")]
    hashed = build_shards(BuildShardsConfig(input=str(tmp_path / "rec"), output=str(tmp_path / "hashed"), tasks=tasks,
                                            dev_fraction=0, test_fraction=0,
                                            crop=CropConfig(pre_event=10, negatives_per_recording=1)), progress=False)
    assert sum(hashed["counts"]["no_event_segments_per_task"].values()) == 4     # every eventless recording
    # a sidecar edited without changing its size: a resumed build into the same output refuses it
    sidecar = tmp_path / "rec" / "rollout3.episode.json"
    edited = sidecar.read_text().replace('"t_star": null', '"t_star": 9999')
    assert len(edited) == sidecar.stat().st_size and edited != sidecar.read_text()
    sidecar.write_text(edited)
    with pytest.raises(ValueError, match=r"other recordings.*1 recordings changed \(size or sidecar\).*rollout3"):
        build_shards(BuildShardsConfig(input=str(tmp_path / "rec"), output=str(tmp_path / "shards"), tasks=tasks,
                                       dev_fraction=0, test_fraction=0, crop=crop), progress=False)
    with pytest.raises(ValueError, match="crop.negatives_per_recording.*1 with crop.negative_tasks 'recorded'"):
        CropConfig(negatives_per_recording=2, negative_tasks="recorded")
    (tmp_path / "rec" / "rollout2.episode.json").write_text("[]")
    with pytest.raises(RecordingError, match="rollout2.episode.json: expected a JSON object with a 'task' field"):
        build_shards(BuildShardsConfig(input=str(tmp_path / "rec"), output=str(tmp_path / "bad"), tasks=tasks,
                                       dev_fraction=0, test_fraction=0, crop=crop), progress=False)


def test_window_repeat_lists_in_window_examples_r_times_and_nothing_else(shards):
    """data.window_repeat (issue 18's class-balance flag): examples whose position-0 label is in the BPT window
    appear r times, every other example once; 1 (the default) is the plain list."""
    vocab = BPTVocab(20)
    plain, tripled = dataset(shards), dataset(shards, window_repeat=3)
    def counts(ds):
        out = {}
        for s, t in ds.examples:
            out[(int(s), int(t))] = out.get((int(s), int(t)), 0) + 1
        return out
    a, b = counts(plain), counts(tripled)
    assert set(a) == set(b) and all(v == 1 for v in a.values())
    for (s, t), n in b.items():
        t_star = plain.segments[s]["meta"]["t_star"]
        in_window = vocab.label(t - t_star) != vocab.ow_id
        assert n == (3 if in_window else 1), (s, t, t_star)
    assert sum(b.values()) > len(a)
    with pytest.raises(ValueError, match="data.window_repeat"):
        dataset(shards, window_repeat=0)


def test_rare_button_repeat_lists_rare_first_keys_b_times_times_the_window_repeat(shards):
    """data.rare_button_repeat (issue 18's rare-key flag): an example whose first button label has a share below
    rare_button_share among its task's examples is listed b times, multiplied with window_repeat; 1 is the plain."""
    vocab, plain = BPTVocab(20), dataset(shards)
    first = {(int(s), int(t)): int(plain.action_targets(i)[0][0]) for i, (s, t) in enumerate(plain.examples)}
    ids, counts = np.unique(list(first.values()), return_counts=True)
    for share in (0.05, 0.1):
        rare = {int(b) for b, n in zip(ids, counts) if n < share * len(first)}
        assert 0 < len(rare) < len(ids)
        listed = {}
        for s, t in dataset(shards, rare_button_repeat=4, rare_button_share=share, window_repeat=3).examples:
            listed[(int(s), int(t))] = listed.get((int(s), int(t)), 0) + 1
        assert set(listed) == set(first)
        for (s, t), n in listed.items():
            in_window = vocab.label(t - plain.segments[s]["meta"]["t_star"]) != vocab.ow_id
            assert n == (4 if first[(s, t)] in rare else 1) * (3 if in_window else 1), (s, t, share)
    # shares are per task: split the segments between two tasks and the rare classes follow each task's own counts
    split = dataset(shards)
    for seg in split.segments[:3]:
        seg["meta"] = {**seg["meta"], "task": "craft:crafting_table"}
    steps = [split.examples[split.examples[:, 0] == s, 1] for s in range(len(split.segments))]
    by_task = {}
    for s, (seg, ts) in enumerate(zip(split.segments, steps)):
        by_task.setdefault(seg["meta"]["task"], []).extend(first[(s, int(t))] for t in ts)
    rares = split._rare_first_buttons(split._decision_buttons(steps)[0], 0.1)
    for s, (seg, ts, rare) in enumerate(zip(split.segments, steps, rares)):
        labels = by_task[seg["meta"]["task"]]
        expected = [labels.count(first[(s, int(t))]) < 0.1 * len(labels) for t in ts]
        assert rare.tolist() == expected, s
    for bad in (dict(rare_button_repeat=0), dict(rare_button_repeat=2, rare_button_share=1.0)):
        with pytest.raises(ValueError, match="data.rare_button"):
            dataset(shards, **bad)


def test_task_balance_lists_each_tasks_examples_round_largest_over_its_count_times(tmp_path, shards):
    """data.task_balance (issue 18's task-balance flag): after the other repeats, every example of a task is listed
    round(largest task's listed count / its own) times; one task alone, or the flag off, lists the plain examples."""
    assert np.array_equal(dataset(shards, window_repeat=2, task_balance=True).examples,
                          dataset(shards, window_repeat=2).examples)   # one task: nothing to balance
    root, out = tmp_path / "rec", tmp_path / "shards"
    ore = "minecraft.mine_block:minecraft.iron_ore"
    for i in range(11):   # 11 : 3 segments of about one length: a factor of about 3.7, rounded to 4 (not cut to 3)
        write_synthetic_recording(root, SyntheticSpec(f"log{i}", num_lines=50, seed=i, increments={LOG: [25 + i % 3]}))
    for i in range(3):
        write_synthetic_recording(root, SyntheticSpec(f"ore{i}", num_lines=50, seed=20 + i, increments={ore: [26]}))
    build_shards(BuildShardsConfig(input=str(root), output=str(out), tasks=["mine:oak_log", "mine:iron_ore"],
                                   dev_fraction=0, test_fraction=0, crop=CropConfig(pre_event=10, bpt_window=20,
                                                                                   post_buffer=5)), progress=False)
    plain, balanced = dataset(out, window_repeat=2), dataset(out, window_repeat=2, task_balance=True)

    def listed(d):
        counts = {}
        for s, t in d.examples:
            key = (d.segments[int(s)]["meta"]["task"], int(s), int(t))
            counts[key] = counts.get(key, 0) + 1
        return counts

    before, after = listed(plain), listed(balanced)
    per_task = {task: sum(n for (k, _, _), n in before.items() if k == task) for task in ("mine:oak_log",
                                                                                          "mine:iron_ore")}
    factor = round(per_task["mine:oak_log"] / per_task["mine:iron_ore"])
    assert factor == 4 and set(after) == set(before)
    for key, n in after.items():
        assert n == before[key] * (factor if key[0] == "mine:iron_ore" else 1), key
    shares = [sum(n for k, n in after.items() if k[0] == task) for task in per_task]
    assert abs(shares[0] - shares[1]) <= per_task["mine:iron_ore"] / 2 + 1   # balanced up to the rounding


def test_change_repeat_lists_button_changes_and_recording_starts_c_times(shards):
    """data.change_repeat (issue 18's keyframe flag): an example whose first button label differs from the previous
    line's label, or whose decision step is line 0 of its recording, is listed c times (times window_repeat)."""
    vocab, plain = BPTVocab(20), dataset(shards)
    listed = {}
    for s, t in dataset(shards, change_repeat=5, window_repeat=2).examples:
        listed[(int(s), int(t))] = listed.get((int(s), int(t)), 0) + 1
    assert set(listed) == {(int(s), int(t)) for s, t in plain.examples}
    changes = starts = 0
    for (s, t), n in listed.items():
        meta = plain.segments[s]["meta"]
        table = load_npy(plain._read(plain.segments[s], "actions.npy"))
        change = t == 0 or table[t - meta["start"], 0] != table[t - 1 - meta["start"], 0]
        changes, starts = changes + change, starts + (t == 0)
        in_window = vocab.label(t - meta["t_star"]) != vocab.ow_id
        assert n == (5 if change else 1) * (2 if in_window else 1), (s, t)
    assert 0 < starts < changes < len(listed)
    with pytest.raises(ValueError, match="data.change_repeat"):
        dataset(shards, change_repeat=0)


def test_post_event_actions_false_masks_the_action_targets_after_t_star_only(shards):
    """data.post_event_actions (issue 18's flag): true (the default) trains every valid step's actions; false masks
    the steps after t* (d > 0) and nothing else."""
    plain, until = dataset(shards), dataset(shards, post_event_actions=False)
    masked = 0
    for i in range(0, len(plain), 3):
        a, b = plain[i], until[i]
        assert np.array_equal(a["action_mask"], a["step_mask"])
        assert np.array_equal(b["action_mask"], a["step_mask"] & (a["event_offset"] <= 0))
        # the dev pass's controls read the same mask without decoding frames
        assert np.array_equal(until.trained_action_targets(i)[2], b["action_mask"])
        assert np.array_equal(plain.trained_action_targets(i)[2], a["action_mask"])
        masked += int((a["step_mask"] & ~b["action_mask"]).sum())
        for key in ("button_ids", "mouse_ids", "bpt_ids", "event_offset", "step_mask"):
            assert np.array_equal(a[key], b[key]), key
    assert masked > 0


def test_no_event_actions_false_masks_every_action_target_of_a_no_event_segment_only(tmp_path):
    """data.no_event_actions (issue 18's flag): false masks the actions of "no event" segments (a policy's own
    failing rollout is not imitated) and nothing of an event crop; the completion labels stay."""
    table = "minecraft.craft_item:minecraft.crafting_table"
    write_synthetic_recording(tmp_path / "rec", SyntheticSpec("with_event", num_lines=50, increments={LOG: [30]}))
    write_synthetic_recording(tmp_path / "rec", SyntheticSpec("eventless", num_lines=40, increments={table: []}))
    build_shards(BuildShardsConfig(input=str(tmp_path / "rec"), output=str(tmp_path / "shards"),
                                   tasks=["mine:oak_log"], dev_fraction=0, test_fraction=0,
                                   crop=CropConfig(pre_event=10, negatives_per_recording=1)), progress=False)
    plain, masked = dataset(tmp_path / "shards"), dataset(tmp_path / "shards", no_event_actions=False)
    seen = {True: 0, False: 0}
    for i, (s, _t) in enumerate(plain.examples):
        a, b = plain[i], masked[i]
        no_event = plain.segments[s]["meta"]["t_star"] is None
        assert np.array_equal(a["action_mask"], a["step_mask"])
        assert np.array_equal(b["action_mask"], np.zeros_like(a["step_mask"]) if no_event else a["step_mask"])
        assert np.array_equal(masked.trained_action_targets(i)[2], b["action_mask"])
        for key in ("button_ids", "mouse_ids", "bpt_ids", "event_offset", "step_mask"):
            assert np.array_equal(a[key], b[key]), key
        seen[no_event] += 1
    assert seen[True] > 0 and seen[False] > 0


def test_history_dropout_shows_the_current_frame_in_every_slot_and_keeps_the_labels(shards):
    """data.history_dropout (issue 18's copycat flag): a seeded share of the examples shows frame t in all F slots,
    the others their plain stack; labels never change and the draw is a function of (seed, index)."""
    plain, dropped = dataset(shards), dataset(shards, history_dropout=0.5)
    inside = [i for i, (s, t) in enumerate(plain.examples) if t >= plain.segments[s]["meta"]["start"] + 3][:40]
    hits = 0
    for i in inside:
        a, b = plain[i], dropped[i]
        assert not all(np.array_equal(a["frames"][0], f) for f in a["frames"][1:])  # a plain stack moves
        for key in ("button_ids", "mouse_ids", "bpt_ids", "event_offset", "step_mask"):
            assert np.array_equal(a[key], b[key]), key
        if dropped.drops_history(i):
            hits += 1
            assert all(np.array_equal(f, a["frames"][-1]) for f in b["frames"])
        else:
            assert np.array_equal(a["frames"], b["frames"])
    assert 10 < hits < 30
    assert [dataset(shards, history_dropout=0.5).drops_history(i) for i in inside] == \
        [dropped.drops_history(i) for i in inside]
    with pytest.raises(ValueError, match="data.history_dropout"):
        dataset(shards, history_dropout=1.0)


def test_action_targets_are_the_examples_own_targets_without_decoding_frames(shards):
    ds = dataset(shards)
    for i in (0, len(ds) // 2, len(ds) - 1):
        button_ids, mouse_ids, valid = ds.action_targets(i)
        item = ds[i]
        assert np.array_equal(button_ids, item["button_ids"]) and np.array_equal(mouse_ids, item["mouse_ids"])
        assert np.array_equal(valid, item["step_mask"]) and ds.task_of(i) == "mine:oak_log"
        s, t = (int(x) for x in ds.examples[i])                 # against the stored table, read here
        meta = ds.segments[s]["meta"]
        table = load_npy(ds._read(ds.segments[s], "actions.npy"))
        rows = np.arange(t, min(t + 6, meta["stop"])) - meta["start"]
        assert np.array_equal(button_ids[valid], table[rows, 0]) and np.array_equal(mouse_ids[valid], table[rows, 1])
    assert not ds.action_targets(len(ds) - 1)[2].all()       # the last example runs past its segment


def test_history_lines_space_the_stack_and_repeat_the_first_line_before_the_start():
    assert history_lines(25, 2, 20) == [5, 25] and history_lines(25, 3, 10) == [5, 15, 25]
    assert history_lines(12, 3, 10) == [0, 2, 12] and history_lines(12, 3, 10, first=4) == [4, 4, 12]
    assert history_lines(7, 4, 1) == [4, 5, 6, 7] and history_span(2, 20) == 21 and history_span(4, 1) == 4


def test_spaced_frames_are_every_sth_line_of_the_contiguous_stack_and_short_context_is_refused(shards, tmp_path):
    # a build whose segments store 7 context lines: a 3-frame stack 3 steps apart reaches back 7 lines
    root = tmp_path / "rec"
    for i in range(2):
        write_synthetic_recording(root, SyntheticSpec(f"s{i}", num_lines=50, seed=i, increments={LOG: [30 + i]}))
    out = tmp_path / "shards"
    build_shards(BuildShardsConfig(input=str(root), output=str(out), tasks=["mine:oak_log"], dev_fraction=0,
                                   test_fraction=0, crop=CropConfig(pre_event=10, post_buffer=2, context_frames=7)),
                 progress=False)
    spaced = dataset(out, num_frames=3, frame_spacing=3, drop_null_actions=False)
    contiguous = dataset(out, num_frames=7, drop_null_actions=False)
    assert spaced.examples.tolist() == contiguous.examples.tolist()
    for k in range(0, len(spaced), 5):
        a, b = spaced[k]["frames"], contiguous[k]["frames"]
        assert np.array_equal(a, b[[0, 3, 6]])
    assert not np.array_equal(a[0], a[2]), "the stacked frames must differ, or equality proves nothing"
    # the fixture's segments store 4 context lines (the default): a stack reaching back 6 is refused by name
    with pytest.raises(ValueError, match=r"manifest.json: build.crop.context_frames is 4.*frame_spacing=5.*"
                                         r"--crop.context_frames 6"):
        dataset(shards, num_frames=2, frame_spacing=5)
