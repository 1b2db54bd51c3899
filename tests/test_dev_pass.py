"""The trainer's held-out pass (``training/dev_pass.py``): its metrics on schedule, and training left bit-identical."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from test_training import ROOT, base_args, in_process, torchrun

from prismatic_cab.completion.bpt import BPTVocab
from prismatic_cab.models.button_heads import FactorisedButtonHead
from prismatic_cab.training.dev_pass import PHASES, action_controls, dev_example_indices, phase_of
from prismatic_cab.training.distributed import init_distributed
from prismatic_cab.util.ranking import auroc


def records(run_dir):
    rows = [json.loads(line) for line in (Path(run_dir) / "metrics.jsonl").read_text().splitlines()]
    return [r for r in rows if "loss" in r], [r for r in rows if "dev_loss" in r]


DEV = {"max_steps": 5, "save_interval": 0, "dev_interval": 2, "dev_examples": 12, "log_interval": 1}


def test_dev_pass_logs_every_interval_and_the_last_step_and_leaves_training_bit_identical(demo_shards, dev_shards,
                                                                                          tmp_path):
    plain = in_process(demo_shards, tmp_path / "plain", **{k: v for k, v in DEV.items() if not k.startswith("dev")})
    with_dev = in_process(demo_shards, tmp_path / "dev", dev_shards=dev_shards, **DEV)
    train_a, dev_a = records(tmp_path / "plain")
    train_b, dev_b = records(tmp_path / "dev")
    assert not dev_a
    assert [r["loss"] for r in train_a] == [r["loss"] for r in train_b]          # bit-identical
    assert [r["grad_norm"] for r in train_a] == [r["grad_norm"] for r in train_b]
    assert [r["step"] for r in dev_b] == [2, 4, 5]
    for r in dev_b:
        assert r["dev_examples"] == 12 and 0.0 < r["dev_loss"] < 50
        assert {"dev_loss_bpt", "dev_loss_button", "dev_loss_mouse"} <= set(r)
        assert {"dev_bpt_acc_before", "dev_bpt_acc_hit", "dev_bpt_acc_after", "dev_bpt_acc_ow", "dev_bpt_acc_pos0",
                "dev_bpt_acc_pos1_5", "dev_window_auroc", "dev_seconds"} <= set(r)
        parts = {k[len("dev_loss_"):] for k in r if k.startswith("dev_loss_")}
        assert parts == {k[len("loss_"):] for k in train_b[0] if k.startswith("loss_")}
    assert dev_b[0]["dev_loss"] != dev_b[-1]["dev_loss"]      # the model moved between passes
    controls = {k: v for k, v in dev_b[0].items() if k.startswith("dev_control_")}   # the same every pass
    assert set(controls) == {f"dev_control_{p}{c}" for p in ("button", "mouse") for c in ("", "_task")}
    assert all({k: r[k] for k in controls} == controls for r in dev_b)
    assert 0 <= controls["dev_control_button_task"] <= controls["dev_control_button"]
    # the pass is a pure function of the weights: rerunning it on the trained model gives the last record again
    ctx = init_distributed("cpu", "gloo")
    try:
        again = with_dev.dev.run(with_dev.policy, 5)
        expected = by_hand(with_dev)
    finally:
        ctx.teardown()
    assert {k: v for k, v in again.items() if k != "dev_seconds"} == \
        {k: v for k, v in dev_b[-1].items() if k != "dev_seconds"}
    # and each figure is the one its name says: one forward over all dev examples, counted here by hand
    assert expected["dev_bpt_acc_pos0"] != expected["dev_bpt_acc_pos1_5"]   # so a swap of the two would show
    assert {k: again[k] for k in expected} == pytest.approx(expected, abs=1e-5)
    assert plain.dev is None


def by_hand(strategy) -> dict:
    """The dev record's BPT accuracies and loss parts, recomputed from one forward over all its dev examples."""
    dev, policy = strategy.dev, strategy.policy
    batch = dev.collate([dev.dataset[int(i)] for i in dev.indices])
    policy.eval()   # as the pass runs it; the caller trains this policy no further
    with torch.no_grad():
        out = policy(batch)
        parts = policy.loss(out, batch)
    mask = batch.step_mask
    correct = (out.completion.argmax(-1) == batch.bpt_ids) & mask
    phases = phase_of(batch.bpt_ids, policy.completion_head.vocab)
    rate = lambda hit, seen: float(hit.sum() / seen.sum()) if seen.any() else None  # noqa: E731
    expected = {"dev_bpt_acc_pos0": rate(correct[:, 0], mask[:, 0]),
                "dev_bpt_acc_pos1_5": rate(correct[:, 1:], mask[:, 1:])}
    for k, phase in enumerate(PHASES):
        hit, seen = correct & (phases == k), mask & (phases == k)
        expected[f"dev_bpt_acc_{phase}"] = rate(hit, seen)
        expected[f"dev_bpt_acc_pos0_{phase}"] = rate(hit[:, 0], seen[:, 0])
    for name in parts.sums:
        expected[f"dev_loss_{name}"] = float(parts.sums[name] / parts.counts[name])
    expected["dev_loss"] = float(sum(parts.sums.values()) / sum(parts.counts.values()))
    return expected


def test_two_ranks_give_the_same_training_losses_with_the_dev_pass_and_the_same_dev_metrics(demo_shards, dev_shards,
                                                                                         reference_run, tmp_path):
    """The plain side is the session's 2-rank reference run (same arguments, no dev pass)."""
    args = {"dev_examples": 10, "dev_interval": 2}
    torchrun(2, base_args(demo_shards, tmp_path / "dev2", dev_shards=dev_shards, **args))
    in_process(demo_shards, tmp_path / "dev1", dev_shards=dev_shards, **args)
    train2, dev2 = records(tmp_path / "dev2")
    plain2, _ = records(reference_run)
    _, dev1 = records(tmp_path / "dev1")
    assert [r["loss"] for r in train2] == [r["loss"] for r in plain2]
    assert [r["step"] for r in dev2] == [2, 4] and len(dev2) == 2      # logged once (rank 0), not per rank
    for one, two in zip(dev1, dev2):   # 10 examples split 5 + 5 over 2 ranks (1 padded row each) = 10 on one rank
        assert one["dev_examples"] == two["dev_examples"] == 10
        assert two["dev_loss"] == pytest.approx(one["dev_loss"], rel=1e-4)
        assert two["dev_window_auroc"] == pytest.approx(one["dev_window_auroc"], abs=1e-6)


def test_the_dev_pass_counts_the_action_targets_the_loss_trains_on(demo_shards, dev_shards, tmp_path):
    """With data.post_event_actions false the steps after t* are no action targets in training; the dev pass's
    button loss, its controls and its button accuracy leave them out too (the dev dataset takes the flag)."""
    masked = in_process(demo_shards, tmp_path / "masked", dev_shards=dev_shards, max_steps=1, dev_examples=24,
                        **{"data.post_event_actions": "false", "data.no_event_actions": "false"})
    dataset, indices = masked.dev.dataset, masked.dev.indices
    assert not dataset.post_event_actions and not dataset.no_event_actions
    assert not masked.loader.dataset.post_event_actions and not masked.loader.dataset.no_event_actions  # training too
    after = sum(int((dataset.action_targets(int(i))[2] & ~dataset.trained_action_targets(int(i))[2]).sum())
                for i in indices)
    assert after > 0   # the dev examples hold post-event steps, so the two definitions differ here
    def button_entropy(targets) -> float:
        ids = np.concatenate([b[v] for b, _, v in (targets(int(i)) for i in indices)])
        p = np.unique(ids, return_counts=True)[1] / len(ids)
        return float(-(p * np.log(p)).sum())
    assert masked.dev.controls["dev_control_button"] == pytest.approx(button_entropy(dataset.trained_action_targets))
    assert masked.dev.controls["dev_control_button"] != pytest.approx(button_entropy(dataset.action_targets))
    batch = masked.dev.collate([dataset[int(i)] for i in indices])
    trained = masked.policy.action_targets(batch)[:, 0]
    after = batch.step_mask[:, 0] & ~trained
    assert after.any()
    # a head that always says the commonest button of the post-event decision steps: its accuracy over the trained
    # targets differs from its accuracy over every step, so the record shows which steps it counted
    button = int(torch.mode(batch.button_ids[:, 0][after]).values)
    masked.policy.button_head = ConstantButton(button, masked.policy.button_head.out_features)
    ctx = init_distributed("cpu", "gloo")
    try:
        record = masked.dev.run(masked.policy, 1)
    finally:
        ctx.teardown()
    hits = batch.button_ids[:, 0] == button
    on_trained = float((hits & trained).sum() / trained.sum())
    assert on_trained != pytest.approx(float((hits & batch.step_mask[:, 0]).sum() / batch.step_mask[:, 0].sum()))
    assert record["dev_button_acc_pos0"] == pytest.approx(on_trained, abs=1e-6)
    # a factorised head with zero weights: P(inventory) = 1/2 and every group uniform, so its per-key mode is the null
    # button (each group's first option) while the joint argmax would be inventory; the accuracy counts the mode
    hidden = masked.policy.vlm.config.text_config.hidden_size
    masked.policy.button_head = FactorisedButtonHead(hidden, masked.policy.action_tokenizer.buttons)
    torch.nn.init.zeros_(masked.policy.button_head.proj.weight)
    ctx = init_distributed("cpu", "gloo")
    try:
        record = masked.dev.run(masked.policy, 1)
    finally:
        ctx.teardown()
    null = batch.button_ids[:, 0] == masked.policy.action_tokenizer.null_button_id
    assert (null & trained).any()
    assert record["dev_button_acc_pos0"] == pytest.approx(float((null & trained).sum() / trained.sum()), abs=1e-6)


class ConstantButton(torch.nn.Module):
    """A button head whose argmax is always ``button``."""

    def __init__(self, button: int, num_buttons: int) -> None:
        super().__init__()
        self.button, self.num_buttons = button, num_buttons

    def forward(self, hidden: torch.Tensor) -> torch.Tensor:
        logits = torch.zeros(*hidden.shape[:-1], self.num_buttons, dtype=hidden.dtype)
        logits[..., self.button] = 1.0
        return logits


def test_dev_shards_that_are_the_training_folder_are_refused(demo_shards, tmp_path):
    with pytest.raises(ValueError, match="is the training data folder"):
        in_process(demo_shards, tmp_path / "run", dev_shards=demo_shards, max_steps=1)


def test_dev_examples_are_fixed_distinct_and_seeded():
    a = dev_example_indices(100, 30, seed=7)
    assert np.array_equal(a, dev_example_indices(100, 30, seed=7)) and len(set(a.tolist())) == 30
    assert not np.array_equal(a, dev_example_indices(100, 30, seed=8))
    assert dev_example_indices(5, 30, seed=7).tolist() == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError, match="no examples"):
        dev_example_indices(0, 3, seed=0)


def test_phases_of_bpt_labels():
    vocab = BPTVocab(20)
    ids = torch.as_tensor(vocab.labels(np.array([-30, -5, -1, 0, 1, 4, 19, 20])))
    assert phase_of(ids, vocab).tolist() == [3, 0, 1, 1, 1, 2, 2, 3]


def test_auroc_counts_ties_half():
    assert auroc(np.array([1.0, 1.0]), np.array([1, 0])) == 0.5
    assert auroc(np.array([3.0, 2.0, 2.0, 1.0]), np.array([1, 1, 0, 0])) == pytest.approx(0.875)
    assert np.isnan(auroc(np.array([1.0, 2.0]), np.array([0, 0])))
    assert ROOT.exists()


class LabelsOnly:
    """A dataset stand-in with targets and tasks only (``action_controls`` decodes no frame)."""

    def __init__(self, rows):
        self.rows = rows   # (task, button ids, mouse ids, step mask) per example

    def trained_action_targets(self, i):
        _, b, m, valid = self.rows[i]
        return np.array(b), np.array(m), np.array(valid)

    def task_of(self, i):
        return self.rows[i][0]


def test_action_controls_are_the_losses_of_the_best_constant_and_of_the_best_task_lookup():
    data = LabelsOnly([("mine", [1, 1], [5, 5], [True, True]), ("mine", [2, 2], [5, 6], [True, True]),
                       ("craft", [3, 3], [7, 7], [True, True]), ("craft", [3, 9], [7, 9], [True, False])])
    controls = action_controls(data, np.array([0, 1, 2, 3]))
    # buttons 1,1,2,2 (mine) and 3,3,3 (craft; the masked 9 is no target): the best constant is their frequencies
    freq = np.array([2, 2, 3]) / 7
    assert controls["dev_control_button"] == pytest.approx(-(freq * np.log(freq)).sum())
    assert controls["dev_control_button_task"] == pytest.approx(4 / 7 * np.log(2))       # craft: always 3
    mouse = np.array([3, 1, 3]) / 7                                                        # 5,5,5,6 | 7,7,7
    assert controls["dev_control_mouse"] == pytest.approx(-(mouse * np.log(mouse)).sum())
    assert controls["dev_control_mouse_task"] == pytest.approx(
        4 / 7 * -(0.75 * np.log(0.75) + 0.25 * np.log(0.25)))
    # no constant distribution does better than the fitted one on the same labels
    labels = np.array([1, 1, 2, 2, 3, 3, 3])
    for q in (np.array([0.3, 0.3, 0.4]), np.array([0.2, 0.2, 0.6])):
        assert -np.log(q[labels - 1]).mean() > controls["dev_control_button"]
