"""Training strategies: ``TrainingStrategy`` holds the shared loop; subclasses say how the model is sharded.

One optimizer step = ``accumulation`` micro-batches per rank. The loss is the sum of all target
losses divided by the *global* number of targets of the step (counted before any forward pass
and all-reduced), times the world size because FSDP averages gradients over ranks -- so 1 rank x
batch 4 and 2 ranks x batch 1 x 2 accumulation steps take the same step. Gradients are reduced
only on the last micro-batch.
"""

from __future__ import annotations

import abc
import contextlib
import sys
import time
from pathlib import Path

import draccus
import torch
import torch.distributed as dist
from tqdm import tqdm

from prismatic_cab.conf.training import TrainConfig
from prismatic_cab.data.collate import Collator
from prismatic_cab.data.dataset import CropDataset
from prismatic_cab.data.loader import ShardLoader
from prismatic_cab.models import get_policy, get_text_tokenizer
from prismatic_cab.models.accounting import flops_per_token, image_tokens_per_frame
from prismatic_cab.overwatch import get_overwatch
from prismatic_cab.training.checkpoint import CheckpointManager, check_compatible, read_train_state
from prismatic_cab.training.distributed import DistContext
from prismatic_cab.training.fsdp import apply_fsdp
from prismatic_cab.training.labels import dataset_bpt_window
from prismatic_cab.training.metrics import MetricsLog, peak_flops, peak_memory_bytes
from prismatic_cab.training.nonfinite import check_finite_step
from prismatic_cab.training.optim.materialize import get_optimizer
from prismatic_cab.training.optim.schedule import WarmupCosine
from prismatic_cab.training.resume import resume_changes
from prismatic_cab.training.run_dir import hold_run_dir
from prismatic_cab.training.sharded_load import build_sharded_pretrained, loads_sharded
from prismatic_cab.training.stateful import AttrStateful, FlatStateful
from prismatic_cab.util.io import atomic_write_json, atomic_write_text

log = get_overwatch("train")


def identity(cfg: TrainConfig) -> dict:
    """What a checkpoint must match to be resumed by this run."""
    return {"model": draccus.encode(cfg.model), "optimizer_type": cfg.optimizer.optimizer_id}


def global_totals(step_parts: list, device, grad_norm: torch.Tensor):
    """Per-part loss sums, target counts and extras of a step, summed over micro-batches and all ranks, and the
    (already global) gradient norm: one all-reduce and one host transfer for all of them, before the update,
    so the non-finite check costs no extra synchronisation."""
    names = {"sums": sorted(step_parts[0].sums), "counts": sorted(step_parts[0].counts),
             "extras": sorted(step_parts[0].extras)}
    flat = torch.stack([sum(getattr(parts, kind)[n].detach().float() for parts in step_parts)
                        for kind, keys in names.items() for n in keys]).to(device)
    dist.all_reduce(flat)
    values = iter(torch.cat([flat, grad_norm.detach().float().reshape(1).to(device)]).tolist())
    sums, counts, extras = ({n: next(values) for n in keys} for keys in names.values())
    return sums, counts, extras, next(values)


class TrainingStrategy(abc.ABC):
    def __init__(self, cfg: TrainConfig, ctx: DistContext) -> None:
        self.cfg, self.ctx = cfg, ctx
        self.run_dir = Path(cfg.run_dir)
        self.run_lock = None  # rank 0's lock on run_dir, held from setup() to the end of train()

    # --- what subclasses decide ------------------------------------------------------------------
    @abc.abstractmethod
    def shard_model(self, policy) -> str:
        """Shard ``policy`` in place over the run's mesh; returns the precision used."""

    def micro_step(self, model, is_last: bool):
        return contextlib.nullcontext()

    def build_model(self):
        """(sharded policy, precision). A pretrained backbone is built on ``meta`` and each rank reads only its
        shards (``sharded_load.py``); a seeded random init is built whole, then sharded."""
        if loads_sharded(self.cfg.model):
            return build_sharded_pretrained(self.cfg.model, self.ctx, self.shard_model)
        policy = get_policy(self.cfg.model, device=self.ctx.device)
        return policy, self.shard_model(policy)

    # --- shared ----------------------------------------------------------------------------------
    def clip_gradients(self, params, max_norm: float) -> torch.Tensor:
        """Clip to ``max_norm`` and return the global norm as a tensor (no host sync here)."""
        grads = [p.grad for p in params if p.grad is not None]
        norm = torch.nn.utils.get_total_norm(grads, foreach=False)
        if hasattr(norm, "full_tensor"):  # a DTensor norm: materialise the global value first
            norm = norm.full_tensor()
        if max_norm > 0:
            torch.nn.utils.clip_grads_with_norm_(params, max_norm, norm, foreach=False)
        return norm

    def setup(self) -> None:
        cfg, ctx = self.cfg, self.ctx
        self.run_lock = hold_run_dir(self.run_dir, ctx.rank, cfg.resume, cfg.overwrite, log)
        torch.manual_seed(cfg.seed)
        self.policy, self.precision = self.build_model()
        self.params = [p for p in self.policy.parameters() if p.requires_grad]
        self.optimizer = get_optimizer(cfg.optimizer, self.policy)
        self.scheduler = WarmupCosine(self.optimizer, cfg.optimizer.lr, cfg.max_steps, cfg.optimizer.warmup_ratio)
        if not cfg.shard_root:
            raise ValueError("data_root: expected a build_shards output folder, got ''")
        tokenizer = get_text_tokenizer(cfg.model)
        dataset = CropDataset(cfg.shard_root, cfg.data.split, tokenizer, cfg.model.num_frames, cfg.model.chunk_len,
                              dataset_bpt_window(cfg), cfg.model.max_text_len,
                              cfg.model.backbone.image_size, seed=cfg.seed,
                              drop_null_actions=cfg.data.drop_null_actions)
        self.loader = ShardLoader(dataset, Collator(tokenizer.pad_id), cfg.global_batch_size, cfg.per_device_batch_size,
                                  cfg.seed, ctx.rank, ctx.world_size, cfg.data.num_workers, cfg.data.prefetch_factor)
        self.checkpoints = CheckpointManager(self.run_dir, ctx.rank, cfg.keep_last)
        self.step, self.tokens_seen = 0, 0
        resume_step = None
        if cfg.resume:
            path = self.checkpoints.latest()
            saved = read_train_state(path)
            check_compatible(saved, identity(cfg), path)
            changes = resume_changes(saved["config"], draccus.encode(cfg), cfg.resume_overrides, str(path))
            state = self.checkpoints.load(path, self.policy, self.optimizer, self.stateful(), ctx.world_size)
            resume_step = self.step
            log.info(f"resumed from {path} at step {self.step} (saved on {state['world_size']} ranks, "
                     f"now {ctx.world_size})")
            for change in changes:
                log.warning(f"resume: {change} (allowed by --resume_overrides)")
        if ctx.is_rank_zero:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            atomic_write_text(self.run_dir / "config.yaml", draccus.dump(cfg))
            atomic_write_json(self.run_dir / "config.json", draccus.encode(cfg))
        self.metrics = MetricsLog(self.run_dir, ctx.is_rank_zero, resume_step, cfg.wandb, draccus.encode(cfg))
        self.flops_per_token = flops_per_token(self.policy)
        self.peak = peak_flops(ctx.device)

    def release_run_dir(self) -> None:
        if self.run_lock is not None:
            self.run_lock.release()

    def train(self) -> dict:
        try:
            self.setup()
        except BaseException:
            self.release_run_dir()
            raise
        cfg, ctx = self.cfg, self.ctx
        accumulation = self.loader.accumulation
        log.info(f"training {cfg.model.completion.head_id} on {ctx.world_size} rank(s) ({ctx.device.type}, "
                 f"{self.precision}), global batch {cfg.global_batch_size} = {cfg.per_device_batch_size} x "
                 f"{ctx.world_size} x {accumulation} accumulation, {cfg.optimizer.optimizer_id}")
        bar = tqdm(total=cfg.max_steps, initial=self.step, desc="train",
                   disable=not (ctx.is_rank_zero and sys.stderr.isatty()))
        last = {}
        try:
            while self.step < cfg.max_steps:
                last = self.train_step(accumulation)
                bar.update(1)
                bar.set_postfix(loss=f"{last['loss']:.3f}")
                if self.step % cfg.log_interval == 0 or self.step == cfg.max_steps:
                    self.metrics.log(last)
                if (cfg.save_interval and self.step % cfg.save_interval == 0) or self.step == cfg.max_steps:
                    self.save()
        finally:
            bar.close()
            self.loader.close()
            self.metrics.close()
            self.release_run_dir()
        return {"step": self.step, "run_dir": str(self.run_dir.resolve()), "last": last,
                "checkpoint": str(self.checkpoints.root / "latest")}

    def train_step(self, accumulation: int) -> dict:
        ctx, policy = self.ctx, self.policy
        start = time.perf_counter()
        batches, wait = [], 0.0
        for _ in range(accumulation):
            _, _, batch = self.loader.next_microbatch()
            wait += self.loader.last_wait_s
            batches.append(batch.to(ctx.device))
        local_targets = torch.stack([policy.target_count(b).float() for b in batches]).sum()
        local_tokens = float(sum(self.sequence_tokens(b) for b in batches))
        counts = torch.stack([local_targets, torch.tensor(local_tokens)]).to(ctx.device)
        dist.all_reduce(counts)  # the step's global number of targets (loss denominator) and tokens
        total_targets, total_tokens = counts[0], float(counts[1])
        step_parts = []
        for i, batch in enumerate(batches):
            with self.micro_step(policy, is_last=i == accumulation - 1):
                parts = policy.loss(policy(batch), batch)
                (parts.total_sum() * ctx.world_size / total_targets).backward()
            step_parts.append(parts)
        norm = self.clip_gradients(self.params, self.cfg.optimizer.max_grad_norm)
        sums, counts, extras, grad_norm = global_totals(step_parts, ctx.device, norm)
        check_finite_step(self.step + 1, sums, grad_norm)  # before the update: a NaN step is never applied
        lr = self.scheduler.lr
        self.optimizer.step()
        self.scheduler.step()
        self.optimizer.zero_grad(set_to_none=True)
        self.step += 1
        self.tokens_seen += int(total_tokens)
        elapsed = time.perf_counter() - start
        record = {"step": self.step,
                  "loss": sum(sums.values()) / max(float(total_targets), 1.0),
                  **{f"loss_{n}": sums[n] / max(counts[n], 1.0) for n in sums},
                  "lr": lr, "grad_norm": grad_norm,
                  "samples_per_s": self.cfg.global_batch_size / elapsed, "tokens_per_s": total_tokens / elapsed,
                  "data_wait_frac": min(1.0, wait / elapsed), "tokens_seen": self.tokens_seen,
                  "peak_memory_bytes": peak_memory_bytes(ctx.device), "step_time_s": elapsed}
        if "bpt_correct" in extras:
            record["bpt_accuracy"] = extras["bpt_correct"] / max(counts["bpt"], 1.0)
        if self.peak is not None:
            record["mfu"] = self.flops_per_token * total_tokens / elapsed / (self.peak * ctx.world_size)
        return record

    def sequence_tokens(self, batch) -> int:
        """Real (non-padding) tokens of a batch: frames' vision tokens + instruction + suffix."""
        per_frame = image_tokens_per_frame(self.policy)
        suffix = self.policy.layout(batch.chunk_len).length
        return int(batch.batch_size * (per_frame * batch.frames.shape[1] + suffix) + batch.text_mask.sum())

    def stateful(self) -> dict:
        """What the checkpointer saves and restores besides the model and optimizer (DCP ``Stateful`` objects)."""
        return {"progress": AttrStateful(self, ("step", "tokens_seen")), "scheduler": FlatStateful(self.scheduler),
                "loader": FlatStateful(self.loader)}

    def save(self) -> None:
        meta = {"step": self.step, "tokens_seen": self.tokens_seen, "world_size": self.ctx.world_size,
                **identity(self.cfg), "config": draccus.encode(self.cfg)}
        path = self.checkpoints.save(self.step, self.policy, self.optimizer, self.stateful(), meta)
        log.info(f"saved {path}")


class FSDPStrategy(TrainingStrategy):
    """FSDP2 over the run's mesh (plain FSDP, or HSDP with ``replicate_degree`` > 1); works on one rank too."""

    def shard_model(self, policy) -> str:
        return apply_fsdp(policy, self.ctx.mesh, self.cfg.precision, self.cfg.activation_checkpointing,
                          self.cfg.reshard_after_forward)

    def micro_step(self, model, is_last: bool):
        model.set_requires_gradient_sync(is_last)
        return contextlib.nullcontext()
