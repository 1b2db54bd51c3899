"""Held-out curves during training: a fixed, seeded set of dev examples, evaluated rank-parallel on a schedule.

Why: training loss says nothing about whether a run learned to *detect* the boundary; the only other
answer used to be an 80-minute study. Every ``dev_interval`` steps and at the last step the trainer
evaluates the same ``dev_examples`` examples of a held-out shard folder (built like the training
shards, from dev-split seeds) and logs, on that step, the losses the training logs (``dev_loss``,
``dev_loss_<part>``), ``dev_window_auroc`` -- the AUROC of the method's per-step completion score s_t
(the one E1 reads: the full kernel for BPT heads, p(done) for binary, ...) at each example's decision
step against the in-window label |t - t*| <= Delta -- and for BPT heads the accuracy by label phase
(``dev_bpt_acc_{before,hit,after,ow}``, and at position 0 alone ``dev_bpt_acc_pos0_{phase}``) and by
chunk position (``dev_bpt_acc_pos0`` vs ``dev_bpt_acc_pos1_{C-1}``); for every method ``dev_button_acc_pos0``, the
share of decision steps whose most likely button token is the recorded one.

It never touches the training state: its own dataset and collation (no loader position moves), no
gradient, no optimizer, and the RNG streams forked around it (dropout or sampling in the forward
cannot shift the training's draws), so a run with the pass has bit-identical training losses to one
without. Every rank evaluates its slice of each global dev batch (padded so all ranks run the same
number of FSDP forwards); sums go through one all-reduce, the per-example scores through one
all-gather, and only then does anything reach the host.

Choices where the issue is silent (written down here):
- The examples are ``min(dev_examples, len)`` indices drawn without replacement by
  ``numpy.random.default_rng([seed, DEV_STREAM])`` over the dev dataset, sorted (same set every pass).
- The window AUROC reads position 0 of each chunk only: the decision step itself, which How-ON reads
  before any teacher-forced BPT token (later positions see the label of the step before).
- Labels use the clean t* (no ``t_star_jitter``): a held-out curve measures the event, not the ablation.
- The action losses come with their constant controls (``action_controls``), as a detector's AUROC comes with
  0.5: ``dev_control_{button,mouse}`` is the entropy of the dev examples' own labels (the loss of the best
  single distribution, fit to the dev set itself) and ``dev_control_{button,mouse}_task`` the entropy given the
  example's task (the best instruction lookup). A ``dev_loss_button`` above them means the action head has not
  learned to read the frames. Optimistic on purpose (no train/dev shift), and without label smoothing.
- The action losses, their controls and ``dev_button_acc_pos0`` count the targets the training's loss counts
  (``CropDataset.trained_action_targets``; the dev dataset takes ``data.post_event_actions``): with that flag false,
  the steps after t* are no action targets in training, and a dev loss over them measured actions never trained
  (a How-ON head conditioned on After tokens it never acted under: dev button loss 1.53 against How-OFF's 0.84 in
  issue 18's eighth-session study).
"""

from __future__ import annotations

import time

import numpy as np
import torch
import torch.distributed as dist

from prismatic_cab.completion.bpt import BPTVocab
from prismatic_cab.data.collate import Collator
from prismatic_cab.data.dataset import CropDataset
from prismatic_cab.models.heads import masked_cross_entropy
from prismatic_cab.util.ranking import auroc

#: keeps the dev-example draw apart from every other (seed, ...)-keyed draw
DEV_STREAM = 0xDE7
#: the E1 tolerance window (``eval.core.metrics.DELTA``; training may not import evaluation)
WINDOW_DELTA = 20
PHASES = ("before", "hit", "after", "ow")


def dev_example_indices(num_examples: int, wanted: int, seed: int) -> np.ndarray:
    """The fixed dev examples: ``min(wanted, num_examples)`` distinct indices, sorted."""
    if num_examples < 1:
        raise ValueError("the dev shard folder has no examples of the chosen split (dev_split)")
    rng = np.random.default_rng([int(seed), DEV_STREAM])
    return np.sort(rng.choice(num_examples, size=min(int(wanted), num_examples), replace=False))


def phase_of(labels: torch.Tensor, vocab: BPTVocab) -> torch.Tensor:
    """Phase index (0 before, 1 hit, 2 after, 3 out-of-window) of BPT class ids."""
    phase = torch.full_like(labels, 2)
    phase[labels < vocab.hit_id] = 0
    phase[labels == vocab.hit_id] = 1
    phase[labels == vocab.ow_id] = 3
    return phase


def entropy(counts: np.ndarray) -> float:
    """Entropy in nats of a histogram (zero bins ignored)."""
    p = counts[counts > 0] / counts.sum()
    return float(-(p * np.log(p)).sum())


def action_controls(dataset: CropDataset, indices: np.ndarray) -> dict[str, float]:
    """The action losses' constant controls on the dev examples ``indices`` (module docstring), from their
    targets alone (no frame decoded); the same on every rank."""
    labels: dict[str, list] = {"button": [], "mouse": []}
    tasks: list[str] = []
    for i in indices:
        button_ids, mouse_ids, valid = dataset.trained_action_targets(int(i))
        labels["button"].append(button_ids[valid])
        labels["mouse"].append(mouse_ids[valid])
        tasks += [dataset.task_of(int(i))] * int(valid.sum())
    tasks_arr, out = np.asarray(tasks), {}
    for part, rows in labels.items():
        ids = np.concatenate(rows)
        out[f"dev_control_{part}"] = entropy(np.unique(ids, return_counts=True)[1])
        out[f"dev_control_{part}_task"] = sum(
            (tasks_arr == task).mean() * entropy(np.unique(ids[tasks_arr == task], return_counts=True)[1])
            for task in np.unique(tasks_arr))
    return out


class DevPass:
    """Builds the dev examples once; ``run`` evaluates them and returns the metrics record of a step."""

    def __init__(self, cfg, ctx, dataset: CropDataset, collate: Collator, is_bpt: bool) -> None:
        self.cfg, self.ctx, self.dataset, self.collate, self.bpt = cfg, ctx, dataset, collate, is_bpt
        self.names: list[str] = []   # the tallies' names, in the order of the summed vector (set by the first batch)
        self.indices = dev_example_indices(len(dataset), cfg.dev_examples, cfg.seed)
        self.controls = action_controls(dataset, self.indices)
        per_rank = cfg.per_device_batch_size
        global_batch = per_rank * ctx.world_size
        self.num_batches = -(-len(self.indices) // global_batch)
        padded = np.full(self.num_batches * global_batch, -1, dtype=np.int64)
        padded[: len(self.indices)] = self.indices
        # rank r takes rows [r * per_rank, (r + 1) * per_rank) of every global dev batch; -1 = padding
        self.rank_rows = padded.reshape(self.num_batches, ctx.world_size, per_rank)[:, ctx.rank]

    def due(self, step: int) -> bool:
        interval = self.cfg.dev_interval
        return step == self.cfg.max_steps or bool(interval and step % interval == 0)

    @torch.no_grad()
    def run(self, policy, step: int) -> dict:
        """The dev metrics record of ``step`` (every rank returns the same record)."""
        start = time.perf_counter()
        devices = [self.ctx.device] if self.ctx.device.type == "cuda" else []
        modes = [(m, m.training) for m in policy.modules()]   # e.g. a frozen vision tower stays in eval mode
        with torch.random.fork_rng(devices=devices):
            policy.eval()
            try:
                sums, scores = self._evaluate(policy)
            finally:
                for module, mode in modes:
                    module.training = mode
        dist.all_reduce(sums)
        gathered = [torch.empty_like(scores) for _ in range(self.ctx.world_size)]
        dist.all_gather(gathered, scores)
        host = sums.cpu().double().numpy()
        table = torch.cat(gathered).cpu().double().numpy()
        return self._record(step, host, table[table[:, 2] > 0], time.perf_counter() - start)

    def _evaluate(self, policy) -> tuple[torch.Tensor, torch.Tensor]:
        """Local tallies (``self.names`` order, (sum, count) each, flat) and (rows, 3) per-example [score,
        in-window, valid] of this rank."""
        device, sums, rows = self.ctx.device, None, []
        for batch_rows in self.rank_rows:
            real = batch_rows >= 0
            picked = np.where(real, batch_rows, self.indices[0])   # padding repeats an example, weight 0
            batch = self.collate([self.dataset[int(i)] for i in picked]).to(device)
            weight = torch.as_tensor(real, device=device)
            batch.step_mask &= weight[:, None]   # the loss's action targets follow (policy.action_targets)
            out = policy(batch)
            tallies = self._tallies(policy, out, batch, policy.loss(out, batch))
            self.names = list(tallies)
            local = torch.stack([value for pair in tallies.values() for value in pair])
            sums = local if sums is None else sums + local
            score = policy.completion_score(out.completion)[:, 0].float()
            in_window = batch.event_offset[:, 0].abs() <= WINDOW_DELTA
            valid = weight & batch.step_mask[:, 0]
            rows.append(torch.stack([score, in_window.float(), valid.float()], dim=1))
        return sums, torch.cat(rows)

    def _tallies(self, policy, out, batch, parts) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """Named (sum, count) pairs: the loss parts (``loss_<part>``), BPT correct / count by phase and by position
        0 vs later, the one-hot camera loss beside a soft one, the decision step's button hits. Named so the record
        reads each by its name, not by where it sits in the all-reduced vector."""
        tallies = {f"loss_{name}": (parts.sums[name].float().detach(), parts.counts[name].float())
                   for name in sorted(parts.sums)}
        count = lambda hit, seen: (hit.sum().float(), seen.sum().float())  # noqa: E731
        if self.bpt:
            mask = batch.step_mask
            correct = (out.completion.argmax(-1) == batch.bpt_ids) & mask
            phase_ids = phase_of(batch.bpt_ids, policy.completion_head.vocab)
            for k, phase in enumerate(PHASES):   # and at position 0 only: read from frames and instruction alone
                hit, seen = correct & (phase_ids == k), mask & (phase_ids == k)
                tallies[f"bpt_{phase}"], tallies[f"bpt_pos0_{phase}"] = count(hit, seen), count(hit[:, 0], seen[:, 0])
            tallies["bpt_pos0"] = count(correct[:, :1], mask[:, :1])
            tallies["bpt_later"] = count(correct[:, 1:], mask[:, 1:])
        targets = policy.action_targets(batch)   # the loss's action targets
        if policy.cfg.camera_target_sigma > 0:   # the soft camera loss's one-hot twin, comparable across runs
            loss_sum, loss_count = masked_cross_entropy(out.mouse_logits, batch.mouse_ids, targets)
            tallies["mouse_onehot"] = (loss_sum.float(), loss_count.float())
        trained = targets[:, 0]   # at the decision step
        button_right = (policy.button_mode(out.button_logits[:, 0]) == batch.button_ids[:, 0]) & trained
        tallies["button_pos0"] = count(button_right, trained)
        return tallies

    def _record(self, step: int, sums: np.ndarray, table: np.ndarray, seconds: float) -> dict:
        tally = {name: (sums[2 * i], sums[2 * i + 1]) for i, name in enumerate(self.names)}
        rate = lambda name: None if tally[name][1] == 0 else float(tally[name][0] / tally[name][1])  # noqa: E731
        losses = {name[len("loss_"):]: pair for name, pair in tally.items() if name.startswith("loss_")}
        total = sum(s for s, _ in losses.values()), sum(c for _, c in losses.values())
        record = {"step": step, "dev_loss": float(total[0] / max(total[1], 1.0))}
        for name, (s, c) in losses.items():
            record[f"dev_loss_{name}"] = float(s / max(c, 1.0))
        record.update(self.controls)
        if self.bpt:
            for phase in PHASES:
                record[f"dev_bpt_acc_{phase}"] = rate(f"bpt_{phase}")
                record[f"dev_bpt_acc_pos0_{phase}"] = rate(f"bpt_pos0_{phase}")
            record["dev_bpt_acc_pos0"] = rate("bpt_pos0")
            record[f"dev_bpt_acc_pos1_{self.cfg.model.chunk_len - 1}"] = rate("bpt_later")
        record["dev_button_acc_pos0"] = rate("button_pos0")
        if self.cfg.model.camera_target_sigma > 0:
            record["dev_loss_mouse_onehot"] = rate("mouse_onehot")
        value = auroc(table[:, 0], table[:, 1] > 0) if len(table) else float("nan")
        record["dev_window_auroc"] = None if np.isnan(value) else value
        record["dev_window_rate"] = float(table[:, 1].mean()) if len(table) else None
        record["dev_examples"] = int(len(table))
        record["dev_seconds"] = round(seconds, 3)
        return record
