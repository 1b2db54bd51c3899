"""Training configs: optimizers (a registry, ``--optimizer.type``), logging, and the training run."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from draccus import ChoiceRegistry

from prismatic_cab.conf.data import DataConfig
from prismatic_cab.conf.experiment import ExperimentConfig
from prismatic_cab.conf.validation import require, require_choice


def _finite(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@dataclass
class OptimizerConfig(ChoiceRegistry):
    lr: float = 2e-5                     # peak learning rate (paper: 2e-5)
    weight_decay: float = 0.1            # decoupled; never on norms, biases, embeddings
    betas: tuple[float, float] = (0.9, 0.999)
    eps: float = 1e-8                    # added to the denominator for numerical stability
    warmup_ratio: float = 0.03           # linear warmup, then cosine to zero
    max_grad_norm: float = 1.0           # global grad-norm clipping (<= 0 disables)

    @classmethod
    def default_choice_name(cls) -> str:
        return "adamw"

    @property
    def optimizer_id(self) -> str:
        return self.get_choice_name(type(self))

    def __post_init__(self) -> None:
        require(_finite(self.lr) and self.lr > 0, "optimizer.lr", "a finite number > 0", self.lr)
        require(_finite(self.weight_decay) and self.weight_decay >= 0, "optimizer.weight_decay",
                "a finite number >= 0", self.weight_decay)
        require(len(self.betas) == 2 and all(_finite(b) and 0 <= b < 1 for b in self.betas), "optimizer.betas",
                "two numbers in [0, 1)", self.betas)
        require(_finite(self.eps) and self.eps > 0, "optimizer.eps", "a finite number > 0", self.eps)
        require(_finite(self.warmup_ratio) and 0 <= self.warmup_ratio < 1, "optimizer.warmup_ratio",
                "a fraction in [0, 1)", self.warmup_ratio)
        require(_finite(self.max_grad_norm), "optimizer.max_grad_norm", "a finite number (<= 0 disables clipping)",
                self.max_grad_norm)


@OptimizerConfig.register_subclass("adamw")
@dataclass
class AdamWConfig(OptimizerConfig):
    pass


@OptimizerConfig.register_subclass("adafactor")
@dataclass
class AdafactorConfig(OptimizerConfig):
    beta2_decay: float = -0.8            # torch.optim.Adafactor semantics (relative step min(lr, 1/sqrt(t)))
    eps2: float = 1e-3                   # Adafactor's second epsilon (relative-step floor)

    def __post_init__(self) -> None:
        super().__post_init__()
        require(_finite(self.beta2_decay) and self.beta2_decay <= 0, "optimizer.beta2_decay",
                "a finite number <= 0 (torch.optim.Adafactor)", self.beta2_decay)
        require(_finite(self.eps2) and self.eps2 > 0, "optimizer.eps2", "a finite number > 0", self.eps2)


@OptimizerConfig.register_subclass("apollo")
@dataclass
class ApolloConfig(OptimizerConfig):
    rank: int = 256                      # projection rank, capped at min(m, n) / 4
    scale_type: str = "channel"          # channel-wise gradient scaling
    scale: float = 1.0                   # gradient-scaling factor of the projected update
    update_proj_gap: int = 200           # steps between new random projections
    proj_seed: int = 0                   # seed of the random projections

    def __post_init__(self) -> None:
        super().__post_init__()
        require(isinstance(self.rank, int) and self.rank >= 1, "optimizer.rank", "an integer >= 1", self.rank)
        require_choice(self.scale_type, "optimizer.scale_type", ("channel", "tensor"))
        require(_finite(self.scale) and self.scale > 0, "optimizer.scale", "a finite number > 0", self.scale)
        require(isinstance(self.update_proj_gap, int) and self.update_proj_gap >= 1, "optimizer.update_proj_gap",
                "an integer >= 1", self.update_proj_gap)

    def rank_for(self, shape: tuple[int, int]) -> int:
        return max(1, min(self.rank, min(shape) // 4))


@OptimizerConfig.register_subclass("apollo-mini")
@dataclass
class ApolloMiniConfig(ApolloConfig):
    rank: int = 1                        # APOLLO-Mini: rank 1, tensor-wise scaling, scale 128
    scale_type: str = "tensor"           # tensor-wise gradient scaling
    scale: float = 128.0                 # gradient-scaling factor of the projected update

    def rank_for(self, shape: tuple[int, int]) -> int:
        return 1


@dataclass
class WandbConfig:
    mode: str = "disabled"               # disabled | offline | online (online needs a login and the network)
    project: str = "prismatic-cab"       # wandb project name
    entity: str | None = None            # never defaulted: your own account/team, or none
    # one wandb run per run dir (training/wandb_run.py): its id is created once and reused by every resume
    name: str | None = None              # the run's display name (None: wandb picks one)
    group: str | None = None             # groups runs in the UI, e.g. the seeds of one method
    tags: list[str] = field(default_factory=list)  # '[a,b]'

    def __post_init__(self) -> None:
        require_choice(self.mode, "wandb.mode", ("disabled", "offline", "online"))
        for name in ("name", "group"):
            value = getattr(self, name)
            require(value is None or (isinstance(value, str) and value.strip() != ""), f"wandb.{name}",
                    "a non-empty string or null", value)
        require(isinstance(self.tags, list) and all(isinstance(t, str) and 0 < len(t) <= 64 for t in self.tags),
                "wandb.tags", "a list of strings of 1 to 64 characters (wandb's limit)", self.tags)


@dataclass
class TrainConfig(ExperimentConfig):
    run_dir: str = "runs/cab"            # checkpoints/, metrics.jsonl, config.{yaml,json}
    data_root: str = ""                  # a build_shards output folder ("" = data.root)
    data: DataConfig = field(default_factory=DataConfig)
    optimizer: OptimizerConfig = field(default_factory=AdamWConfig)
    wandb: WandbConfig = field(default_factory=WandbConfig)

    max_steps: int = 100                 # optimizer steps
    global_batch_size: int = 128         # examples per optimizer step, over all ranks and accumulation
    per_device_batch_size: int = 4       # accumulation = global / (per_device * world_size)
    save_interval: int = 50              # steps between checkpoints (0: only at the end)
    keep_last: int = 2                   # complete checkpoints kept
    resume: bool = False                 # continue from run_dir's latest complete checkpoint
    resume_overrides: list[str] = field(default_factory=list)  # training fields a resume may change ('[max_steps]')
    overwrite: bool = False              # start afresh in a non-empty run_dir (deletes its checkpoints and metrics)
    lease_timeout_s: float = 900.0       # URL run dirs: a lease whose heartbeat is older than this is stale
    log_interval: int = 1                # steps between log lines (metrics.jsonl, stdout, wandb)
    # held-out curves (``training/dev_pass.py``): a fixed, seeded set of examples of a shard folder built from
    # dev-split seeds, evaluated rank-parallel every ``dev_interval`` steps and at the last step
    dev_shards: str = ""                 # a build_shards output folder of held-out recordings ("" = no dev pass)
    dev_split: str = "all"               # its segments: all | train | dev | test (the split label build_shards gave)
    dev_interval: int = 0                # steps between dev passes (0 = only at the last step)
    dev_examples: int = 256              # examples per pass (the same ones every pass)

    device: str = "auto"                 # auto | cpu | cuda
    backend: str = "auto"                # auto (nccl on CUDA, gloo on CPU) | nccl | gloo
    precision: str = "auto"              # auto (bf16 params + fp32 reduce on CUDA, fp32 on CPU) | bf16 | fp32
    activation_checkpointing: bool = False  # recompute decoder-layer activations in the backward pass (less memory)
    replicate_degree: int = 1            # HSDP: replicas x (world / replicas) shards; 1 = plain FSDP
    reshard_after_forward: bool = True   # FSDP: free gathered parameters after forward (false: keep them)

    def __post_init__(self) -> None:
        require(self.max_steps >= 1, "max_steps", "an integer >= 1", self.max_steps)
        require(self.save_interval >= 0, "save_interval", "an integer >= 0", self.save_interval)
        require(self.keep_last >= 1, "keep_last", "an integer >= 1", self.keep_last)
        require(self.global_batch_size >= 1, "global_batch_size", "an integer >= 1", self.global_batch_size)
        require(self.per_device_batch_size >= 1, "per_device_batch_size", "an integer >= 1",
                self.per_device_batch_size)
        require_choice(self.device, "device", ("auto", "cpu", "cuda"))
        require_choice(self.backend, "backend", ("auto", "nccl", "gloo"))
        require_choice(self.precision, "precision", ("auto", "bf16", "fp32"))
        require(self.replicate_degree >= 1, "replicate_degree", "an integer >= 1", self.replicate_degree)
        require_choice(self.dev_split, "dev_split", ("all", "train", "dev", "test"))
        require(isinstance(self.dev_interval, int) and self.dev_interval >= 0, "dev_interval", "an integer >= 0",
                self.dev_interval)
        require(isinstance(self.dev_examples, int) and self.dev_examples >= 1, "dev_examples", "an integer >= 1",
                self.dev_examples)
        require(_finite(self.lease_timeout_s) and self.lease_timeout_s > 0, "lease_timeout_s",
                "a finite number of seconds > 0 (longer than any gap between log or save steps)", self.lease_timeout_s)
        require(not (self.resume and self.overwrite), "overwrite", "false with --resume true (resume keeps the run)",
                self.overwrite)

    @property
    def shard_root(self) -> str:
        return self.data_root or self.data.root
