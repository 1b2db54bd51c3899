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
        self.parts: list[str] = []   # the loss parts, in the order of the summed vector (set by the first batch)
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
        """Local sums (in ``self.keys`` order) and (rows, 3) per-example [score, in-window, valid] of this rank."""
        device, sums, rows = self.ctx.device, None, []
        for batch_rows in self.rank_rows:
            real = batch_rows >= 0
            picked = np.where(real, batch_rows, self.indices[0])   # padding repeats an example, weight 0
            batch = self.collate([self.dataset[int(i)] for i in picked]).to(device)
            weight = torch.as_tensor(real, device=device)
            batch.step_mask &= weight[:, None]   # the loss's action targets follow (policy.action_targets)
            out = policy(batch)
            parts = policy.loss(out, batch)
            local = self._sums(policy, out, batch, parts)
            sums = local if sums is None else sums + local
            score = policy.completion_score(out.completion)[:, 0].float()
            in_window = batch.event_offset[:, 0].abs() <= WINDOW_DELTA
            valid = weight & batch.step_mask[:, 0]
            rows.append(torch.stack([score, in_window.float(), valid.float()], dim=1))
        return sums, torch.cat(rows)

    def _sums(self, policy, out, batch, parts) -> torch.Tensor:
        """Loss sums / counts per part, then BPT correct / count by phase and by position 0 vs later."""
        self.parts = sorted(parts.sums)
        values = [parts.sums[n].float().detach() for n in self.parts] + [parts.counts[n].float() for n in self.parts]
        if self.bpt:
            vocab = policy.completion_head.vocab
            mask = batch.step_mask
            correct = (out.completion.argmax(-1) == batch.bpt_ids) & mask
            phase = phase_of(batch.bpt_ids, vocab)
            for k in range(len(PHASES)):
                values += [(correct & (phase == k)).sum().float(), (mask & (phase == k)).sum().float()]
            for k in range(len(PHASES)):   # position 0 only: read from frames and instruction alone
                values += [(correct & (phase == k))[:, 0].sum().float(), (mask & (phase == k))[:, 0].sum().float()]
            values += [correct[:, :1].sum().float(), mask[:, :1].sum().float(),
                       correct[:, 1:].sum().float(), mask[:, 1:].sum().float()]
        if policy.cfg.camera_target_sigma > 0:   # the soft camera loss's one-hot twin, comparable across runs
            values += list(masked_cross_entropy(out.mouse_logits, batch.mouse_ids, policy.action_targets(batch)))
        trained = policy.action_targets(batch)[:, 0]   # the loss's action targets at the decision step
        button_right = (policy.button_mode(out.button_logits[:, 0]) == batch.button_ids[:, 0]) & trained
        values += [button_right.sum().float(), trained.sum().float()]
        return torch.stack(values)

    def _record(self, step: int, sums: np.ndarray, table: np.ndarray, seconds: float) -> dict:
        n = len(self.parts)
        part_sums, part_counts = sums[:n], sums[n:2 * n]
        record = {"step": step, "dev_loss": float(part_sums.sum() / max(part_counts.sum(), 1.0))}
        for name, s, c in zip(self.parts, part_sums, part_counts):
            record[f"dev_loss_{name}"] = float(s / max(c, 1.0))
        record.update(self.controls)
        rate = lambda hit, count: None if count == 0 else float(hit / count)  # noqa: E731
        if self.bpt:
            rest = sums[2 * n:]
            for k, phase in enumerate(PHASES):
                record[f"dev_bpt_acc_{phase}"] = rate(rest[2 * k], rest[2 * k + 1])
                record[f"dev_bpt_acc_pos0_{phase}"] = rate(rest[8 + 2 * k], rest[9 + 2 * k])
            record["dev_bpt_acc_pos0"] = rate(rest[16], rest[17])
            record[f"dev_bpt_acc_pos1_{self.cfg.model.chunk_len - 1}"] = rate(rest[18], rest[19])
        record["dev_button_acc_pos0"] = rate(sums[-2], sums[-1])
        if self.cfg.model.camera_target_sigma > 0:
            record["dev_loss_mouse_onehot"] = rate(sums[-4], sums[-3])
        value = auroc(table[:, 0], table[:, 1] > 0) if len(table) else float("nan")
        record["dev_window_auroc"] = None if np.isnan(value) else value
        record["dev_window_rate"] = float(table[:, 1].mean()) if len(table) else None
        record["dev_examples"] = int(len(table))
        record["dev_seconds"] = round(seconds, 3)
        return record
