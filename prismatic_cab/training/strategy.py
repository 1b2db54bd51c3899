"""Training strategies: ``TrainingStrategy`` holds the shared loop; subclasses say how the model is sharded.

One optimizer step = ``accumulation`` micro-batches per rank. The loss is the sum of all target
losses divided by the *global* number of targets of the step (counted before any forward pass,
all-reduced asynchronously while the first forward runs), and FSDP2 sums gradients over ranks
(divide factor 1, ``fsdp.py``) -- so 1 rank x batch 4 and 2 ranks x batch 1 x 2 accumulation
steps take the same step. Gradients are reduced only on the last micro-batch. Metrics reach the
host only on log/save/last steps (``step_sync.py``); the BPT loss and accuracy per chunk position
travel as extras in the same all-reduce (no extra sync). The run dir may be a local folder or an
fsspec URL (``location.py``): on log and save steps rank 0 also refreshes its run-dir lease and
uploads ``metrics.jsonl`` there (host I/O, throttled; nothing for a local folder). With ``--dev_shards``
a held-out pass (``dev_pass.py``) logs its own line on its steps, without touching the training state.
"""

from __future__ import annotations

import abc
import contextlib
import sys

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
from prismatic_cab.training.dev_pass import DevPass
from prismatic_cab.training.distributed import DistContext
from prismatic_cab.training.fsdp import apply_fsdp
from prismatic_cab.training.labels import dataset_bpt_window
from prismatic_cab.training.location import Location
from prismatic_cab.training.matmul_peak import measure_matmul_flops
from prismatic_cab.training.metrics import MetricsLog, peak_flops, peak_memory_bytes
from prismatic_cab.training.nonfinite import check_finite_step
from prismatic_cab.training.optim.materialize import get_optimizer
from prismatic_cab.training.optim.schedule import WarmupCosine
from prismatic_cab.training.resume import resume_changes
from prismatic_cab.training.run_dir import hold_run_dir
from prismatic_cab.training.scheduled_sampling import scheduled_uniforms
from prismatic_cab.training.sharded_load import build_sharded_pretrained, loads_sharded
from prismatic_cab.training.stateful import AttrStateful, FlatStateful
from prismatic_cab.training.step_sync import PhaseTimer, StepSync

log = get_overwatch("train")


def bpt_position_metrics(extras: dict[str, float]) -> dict[str, float]:
    """``bpt_loss_pos{i}`` / ``bpt_acc_pos{i}`` from the head's per-position sums (``heads.bpt_position_extras``);
    empty for the scalar baselines."""
    out = {}
    i = 0
    while f"bpt_count_pos{i}" in extras:
        count = max(extras[f"bpt_count_pos{i}"], 1.0)
        out[f"bpt_loss_pos{i}"] = extras[f"bpt_sum_pos{i}"] / count
        out[f"bpt_acc_pos{i}"] = extras[f"bpt_correct_pos{i}"] / count
        i += 1
    return out


def identity(cfg: TrainConfig) -> dict:
    """What a checkpoint must match to be resumed by this run."""
    return {"model": draccus.encode(cfg.model), "optimizer_type": cfg.optimizer.optimizer_id}


class TrainingStrategy(abc.ABC):
    def __init__(self, cfg: TrainConfig, ctx: DistContext) -> None:
        self.cfg, self.ctx = cfg, ctx
        self.run_dir = Location(cfg.run_dir, "run_dir")
        self.run_lock = None  # rank 0's lock (or lease) on run_dir, held from setup() to the end of train()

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
        self.run_lock = hold_run_dir(self.run_dir, ctx.rank, cfg.resume, cfg.overwrite, log, cfg.lease_timeout_s)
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
                              drop_null_actions=cfg.data.drop_null_actions, t_star_jitter=cfg.data.t_star_jitter,
                              window_repeat=cfg.data.window_repeat, rare_button_repeat=cfg.data.rare_button_repeat,
                              rare_button_share=cfg.data.rare_button_share, change_repeat=cfg.data.change_repeat,
                              history_dropout=cfg.data.history_dropout,
                              post_event_actions=cfg.data.post_event_actions,
                              no_event_actions=cfg.data.no_event_actions, task_balance=cfg.data.task_balance,
                              frame_spacing=cfg.model.frame_spacing)
        self.loader = ShardLoader(dataset, Collator(tokenizer.pad_id), cfg.global_batch_size, cfg.per_device_batch_size,
                                  cfg.seed, ctx.rank, ctx.world_size, cfg.data.num_workers, cfg.data.prefetch_factor)
        self.dev = self.build_dev_pass(tokenizer)
        if self.dev is not None and self.dev.dataset.preprocessing != dataset.preprocessing:
            raise ValueError(f"dev_shards: {cfg.dev_shards} holds frames of {self.dev.dataset.preprocessing.to_json()}"
                             f", the training data {cfg.shard_root} of {dataset.preprocessing.to_json()}: held-out "
                             "curves need the training preprocessing (rebuild the dev shards with its build settings)")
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
            self.run_dir.mkdir()
            (self.run_dir / "config.yaml").write_text(draccus.dump(cfg))
            (self.run_dir / "config.json").write_json(draccus.encode(cfg))
        self.metrics = MetricsLog(self.run_dir, ctx.is_rank_zero, resume_step, cfg.wandb, draccus.encode(cfg),
                                  saved_state=saved if cfg.resume else None)  # its wandb run id, if any
        self.flops_per_token = flops_per_token(self.policy)
        self.peak = peak_flops(ctx.device)
        self.matmul_flops = measure_matmul_flops() if ctx.device.type == "cpu" else None
        self.sync, self.timer = StepSync(ctx.device, cfg.max_steps), PhaseTimer(ctx.device)

    def build_dev_pass(self, tokenizer) -> DevPass | None:
        """The held-out curves' examples (``dev_pass.py``), or None without ``--dev_shards``."""
        cfg = self.cfg
        if not cfg.dev_shards:
            return None
        same = Location(cfg.dev_shards, "dev_shards").resolve() == Location(cfg.shard_root, "data_root").resolve()
        if same and cfg.dev_split in ("all", cfg.data.split):
            raise ValueError(f"dev_shards: {cfg.dev_shards} is the training data folder and dev_split "
                             f"{cfg.dev_split!r} includes the training split {cfg.data.split!r}; give a held-out "
                             "shard folder, or --dev_split dev for this folder's dev split")
        dataset = CropDataset(cfg.dev_shards, cfg.dev_split, tokenizer, cfg.model.num_frames, cfg.model.chunk_len,
                              dataset_bpt_window(cfg), cfg.model.max_text_len, cfg.model.backbone.image_size,
                              seed=cfg.seed, drop_null_actions=cfg.data.drop_null_actions, t_star_jitter=0,
                              post_event_actions=cfg.data.post_event_actions,
                              no_event_actions=cfg.data.no_event_actions, frame_spacing=cfg.model.frame_spacing)
        return DevPass(cfg, self.ctx, dataset, Collator(tokenizer.pad_id), cfg.model.completion.head_id == "bpt")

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
                record = self.train_step(accumulation)
                bar.update(1)
                if record is not None:  # a sync step (log, save or last): the only ones with host metrics
                    last = record
                    bar.set_postfix(loss=f"{last['loss']:.3f}")
                    if self.step % cfg.log_interval == 0 or self.step == cfg.max_steps:
                        self.metrics.log(last)
                        self.heartbeat()
                if self.dev is not None and self.dev.due(self.step):
                    self.metrics.log(self.dev.run(self.policy, self.step))
                if (cfg.save_interval and self.step % cfg.save_interval == 0) or self.step == cfg.max_steps:
                    self.save()
                    self.metrics.flush()
                    self.heartbeat(force=True)
        finally:
            bar.close()
            self.loader.close()
            self.metrics.close()
            self.release_run_dir()
        return {"step": self.step, "run_dir": self.run_dir.resolve(), "last": last,
                "checkpoint": str(self.checkpoints.root / "latest")}

    def heartbeat(self, force: bool = False) -> None:
        """Rank 0: refresh the run-dir lease of a URL run dir (throttled unless ``force``); a no-op locally."""
        if self.run_lock is not None:
            self.run_lock.heartbeat(force)

    def sync_step(self, step: int) -> bool:
        """Log, save and last steps: the only steps whose metrics (and non-finite check) reach the host."""
        cfg = self.cfg
        return (step % cfg.log_interval == 0 or step == cfg.max_steps
                or bool(cfg.save_interval and step % cfg.save_interval == 0))

    def train_step(self, accumulation: int) -> dict | None:
        """One optimizer step; returns the metrics record on sync steps, None (no host sync) on the others."""
        ctx, policy, timer = self.ctx, self.policy, self.timer
        step = self.step + 1
        timer.start()
        batches, wait, local_tokens = [], 0.0, 0
        for _ in range(accumulation):
            _, _, batch = self.loader.next_microbatch()
            wait += self.loader.last_wait_s
            local_tokens += self.sequence_tokens(batch)  # on the host batch: no device sync
            batches.append(batch.to(ctx.device))
        timer.mark("loader")
        targets = torch.stack([policy.target_count(b).float() for b in batches]).sum().reshape(1)
        pending = dist.all_reduce(targets, async_op=True)  # the global loss denominator, needed at backward
        timer.mark("counting")
        step_parts = []
        for i, batch in enumerate(batches):
            with self.micro_step(policy, is_last=i == accumulation - 1):
                bpt_inputs = self.phase_inputs(step, i, batch)
                parts = policy.loss(policy(batch, bpt_inputs=bpt_inputs), batch)
                if pending is not None:
                    pending.wait()
                    pending = None
                (parts.total_sum() / targets[0]).backward()  # FSDP2 sums gradients over ranks (fsdp.py)
            step_parts.append(parts)
        timer.mark("forward_backward")
        norm = self.clip_gradients(self.params, self.cfg.optimizer.max_grad_norm)
        timer.mark("clipping")
        self.sync.note(step, step_parts, norm, local_tokens, wait)
        totals = self.sync.collect(step, step_parts, norm, targets) if self.sync_step(step) else None
        if totals is not None:  # before the update: a NaN step is never applied
            check_finite_step(step, totals.sums, totals.grad_norm)
        timer.mark("metrics")
        lr = self.scheduler.lr
        self.optimizer.step()
        self.scheduler.step()
        self.optimizer.zero_grad(set_to_none=True)
        self.step = step
        timer.mark("optimizer")
        if totals is None:
            return None
        self.tokens_seen += totals.tokens
        elapsed, steps, wait = self.sync.interval()  # host time over the steps since the last sync
        sums, counts = totals.sums, totals.counts
        record = {"step": self.step,
                  "loss": sum(sums.values()) / max(totals.targets, 1.0),
                  **{f"loss_{n}": sums[n] / max(counts[n], 1.0) for n in sums},
                  "lr": lr, "grad_norm": totals.grad_norm,
                  "samples_per_s": self.cfg.global_batch_size * steps / elapsed,
                  "tokens_per_s": totals.tokens / elapsed, "data_wait_frac": min(1.0, wait / elapsed),
                  "tokens_seen": self.tokens_seen, "peak_memory_bytes": peak_memory_bytes(ctx.device),
                  "step_time_s": elapsed / steps}
        if "bpt_correct" in totals.extras:
            record["bpt_accuracy"] = totals.extras["bpt_correct"] / max(counts["bpt"], 1.0)
        record.update(bpt_position_metrics(totals.extras))
        if self.peak is not None:
            record["mfu"] = self.flops_per_token * totals.tokens / elapsed / (self.peak * ctx.world_size)
        if self.matmul_flops is not None:   # CPU: against this box's own fp32 GEMM, measured at start-up
            record["achieved_flops_per_s"] = self.flops_per_token * totals.tokens / elapsed
            record["matmul_flops_per_s"] = self.matmul_flops * ctx.world_size
            record["flops_efficiency"] = record["achieved_flops_per_s"] / record["matmul_flops_per_s"]
        timer.mark("metrics")
        return record

    def phase_inputs(self, step: int, micro: int, batch):
        """The BPT tokens fed into PHASE_t: the labels, or (``model.completion.scheduled_sampling`` > 0) a mix with
        the model's own samples drawn from uniforms of (seed, step, row of the global batch)."""
        completion = self.cfg.model.completion
        if completion.head_id != "bpt" or completion.scheduled_sampling == 0.0:
            return None  # forward feeds the labels: bit-identical to training without the option
        start = (micro * self.ctx.world_size + self.ctx.rank) * self.cfg.per_device_batch_size
        uniforms = scheduled_uniforms(self.cfg.seed, step, self.cfg.global_batch_size, batch.chunk_len, start,
                                      batch.batch_size)
        return self.policy.scheduled_bpt_inputs(batch, uniforms)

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
                **identity(self.cfg), "config": draccus.encode(self.cfg),
                "wandb_run_id": self.metrics.wandb_run_id}  # rank 0's (it writes train_state.json); or None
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
