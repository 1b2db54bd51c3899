"""Configs of the benchmark and sweep scripts (``vla_scripts/bench_*.py``, ``gpu_check.py``, ``sweep_testbed.py``),
in the package so they are unit-tested and parsed like every other script's (``conf.experiment.parse_cli``).

Every field carries an inline comment: draccus prints it as the field's ``--help`` text. Default paths are
absolute, under the repository root (as the scripts computed them from their own location).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from prismatic_cab.conf.validation import require

#: the repository root (``configs/`` lives there)
REPO_ROOT = Path(__file__).resolve().parents[2]


# --- vla_scripts/bench_data.py ------------------------------------------------------------------------------------
@dataclass
class BenchDataConfig:
    recordings: str = "runs/demo/recordings"  # a folder of VPT-format recordings
    samples: int = 400                   # training samples read and timed
    batch_size: int = 8                  # samples per batch


# --- vla_scripts/bench_eval.py ------------------------------------------------------------------------------------
@dataclass
class BenchEvalConfig:
    export: str = ""                      # an export folder ("" = tiny random How-ON and How-OFF exports)
    bank: str = ""                        # a bank folder ("" = a small noised-expert bank)
    episodes: int = 8                     # bank episodes scored
    e2_steps: int = 200                   # closed-loop horizon per E2 episode
    e2_episodes: int = 8                  # E2 episodes run together
    batch_size: int = 16                 # queries per policy call
    replicates: int = 2000               # bootstrap replicates timed
    bootstrap_episodes: int = 3200       # episodes in the timed bootstrap


# --- vla_scripts/bench_load.py ------------------------------------------------------------------------------------
SIZE_FIELDS = ("vision_hidden_size", "vision_num_layers", "vision_num_heads", "vision_intermediate_size",
               "text_hidden_size", "text_num_layers", "text_num_heads", "text_num_kv_heads", "text_head_dim",
               "text_intermediate_size", "text_vocab_size")


@dataclass
class BenchLoadConfig:
    ranks: int = 2                       # torchrun ranks
    vision_hidden_size: int = 768        # vision tower width
    vision_num_layers: int = 12          # vision tower depth
    vision_num_heads: int = 12           # vision attention heads
    vision_intermediate_size: int = 3072  # vision MLP width
    text_hidden_size: int = 2048         # decoder width
    text_num_layers: int = 8             # decoder depth
    text_num_heads: int = 8              # decoder query heads
    text_num_kv_heads: int = 1           # decoder key/value heads
    text_head_dim: int = 256             # decoder head dimension
    text_intermediate_size: int = 8192   # decoder MLP width
    text_vocab_size: int = 65536         # text vocabulary size
    role: str = "driver"                 # driver | write | old | new (the last three are internal)
    folder: str = ""                     # internal: the checkpoint folder
    out_dir: str = ""                    # internal: where each rank writes its figures


# --- vla_scripts/bench_sim.py -------------------------------------------------------------------------------------
@dataclass
class BenchSimConfig:
    steps: int = 2000                    # env steps per task at 224x224
    episodes: int = 4                    # recorded expert episodes (<= 4)
    repeats: int = 3                     # runs per task; the best is reported


# --- vla_scripts/bench_train.py -----------------------------------------------------------------------------------
# overrides on top of --model_config (the tiny config): "small" is the compute-bound size of issue 12
BENCH_TRAIN_SIZES = {"tiny": (),
         "small": ("--model.backbone.text_hidden_size", "256", "--model.backbone.text_intermediate_size", "1024",
                   "--model.backbone.text_num_layers", "4", "--model.backbone.text_num_heads", "4",
                   "--model.backbone.text_head_dim", "64")}


@dataclass
class BenchTrainConfig:
    data_root: str = "runs/demo/shards"  # a build_shards output
    steps: int = 20                      # timed steps of each loop, per run
    warmup: int = 3                      # untimed steps before each timed run
    runs: int = 3                        # interleaved full/bare runs; medians are reported
    per_device_batch_size: int = 4       # examples per rank per step
    log_interval: int = 10               # the full loop's host syncs (metrics) happen every this many steps
    num_workers: int = 1                 # the full loop's loader worker processes (0 = load in the training process)
    size: str = "tiny"                   # tiny | small (see BENCH_TRAIN_SIZES)
    model_config: str = str(REPO_ROOT / "configs" / "cab_tiny.yaml")  # experiment config to train (YAML)

    def __post_init__(self) -> None:
        if self.size not in BENCH_TRAIN_SIZES:
            raise ValueError(f"size: expected one of {sorted(BENCH_TRAIN_SIZES)}, got {self.size!r}")
        for name in ("steps", "runs", "per_device_batch_size", "log_interval"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected an integer >= 1, got {getattr(self, name)}")


# --- vla_scripts/bench_compile.py ---------------------------------------------------------------------------------
#: how the policy is compiled: not at all, each FSDP unit (vision tower, every decoder layer) before sharding, or the
#: whole policy's forward (embeddings, heads and loss inputs too)
COMPILE_MODES = ("eager", "blocks", "policy")


@dataclass
class BenchCompileConfig:
    model_config: str = str(REPO_ROOT / "configs" / "testbed" / "cab_when.yaml")  # experiment config (YAML)
    # train.py overrides of the model: the study's lever rows (wide backbone, 2 frames, vision tower trained)
    overrides: list[str] = field(default_factory=lambda: ["--model.backbone.type", "paligemma-tiny-wide",
                                                          "--model.num_frames", "2", "--model.freeze_vision", "false"])
    modes: list[str] = field(default_factory=lambda: list(COMPILE_MODES))  # measured, eager first (the baseline)
    batch_size: int = 8                  # examples per step (one rank: the study's per-device batch)
    steps: int = 20                      # timed steps per run
    warmup: int = 3                      # untimed steps after the first (compiling) one
    runs: int = 2                        # interleaved runs of every mode, each in a fresh process; medians reported
    threads: int = 1                     # intra-op threads (the study runs one rank per core with one thread)

    def __post_init__(self) -> None:
        require(len(self.modes) >= 1 and self.modes[0] == "eager" and set(self.modes) <= set(COMPILE_MODES)
                and len(set(self.modes)) == len(self.modes), "modes",
                f"distinct modes of {list(COMPILE_MODES)}, eager first (the baseline of the ratios)", self.modes)
        for name in ("batch_size", "steps", "runs", "threads"):
            require(getattr(self, name) >= 1, name, "an integer >= 1", getattr(self, name))
        require(self.warmup >= 0, "warmup", "an integer >= 0", self.warmup)


# --- vla_scripts/gpu_check.py -------------------------------------------------------------------------------------
@dataclass
class GpuCheckConfig:
    out: str = ""                                  # also write the JSON here (e.g. docs/results/gpu_check.json)
    # checks to run: nccl | precision | memory_3b
    sections: list[str] = field(default_factory=lambda: ["nccl", "precision", "memory_3b"])
    # model sizes of the bf16-vs-fp32 check (BENCH_TRAIN_SIZES)
    precision_sizes: list[str] = field(default_factory=lambda: ["tiny", "small"])
    precision_steps: int = 20            # optimizer steps of the precision check
    precision_batch: int = 4             # batch size of the precision check
    precision_rtol: float = 0.02                   # max |loss_bf16 - loss_fp32| / loss_fp32 over the steps
    memory_config: str = str(REPO_ROOT / "configs" / "cab_paligemma_3b.yaml")  # experiment config of the memory check
    # optimizers whose peak memory is measured
    memory_optimizers: list[str] = field(default_factory=lambda: ["adamw", "apollo-mini"])
    memory_batches: list[int] = field(default_factory=lambda: [1, 4])  # per-device batch sizes measured
    memory_steps: int = 3                          # timed steps after one warm-up step
    plan_tolerance: float = 0.10                   # |measured - plan| / measured
    nccl_megabytes: int = 64             # all-reduce payload of the NCCL check

    def __post_init__(self) -> None:
        unknown = sorted(set(self.sections) - {"nccl", "precision", "memory_3b"})
        if unknown:
            raise ValueError(f"sections: unknown {unknown}; expected a subset of ['nccl', 'precision', 'memory_3b']")
        bad = sorted(set(self.precision_sizes) - set(BENCH_TRAIN_SIZES))
        if bad:
            raise ValueError(f"precision_sizes: unknown {bad}; expected a subset of {sorted(BENCH_TRAIN_SIZES)}")
        if self.precision_steps < 1 or self.memory_steps < 1:
            raise ValueError("precision_steps / memory_steps: expected integers >= 1")


# --- vla_scripts/sweep_testbed.py ---------------------------------------------------------------------------------
#: setting -> (model overrides, frame size of its shards)
SWEEP_MODELS: dict[str, tuple[tuple[str, ...], int]] = {
    "tiny": (("--model.backbone.type", "paligemma-tiny", "--model.freeze_vision", "true"), 224),
    "testbed": (("--model.backbone.type", "paligemma-testbed", "--model.freeze_vision", "false"), 112),
    "wide": (("--model.backbone.type", "paligemma-tiny-wide", "--model.freeze_vision", "false"), 224),
}


@dataclass
class SweepConfig:
    out: str = ""                                   # sweep folder
    data: dict[str, str] = field(default_factory=dict)       # data volume name -> 224 px shard folder
    data_112: dict[str, str] = field(default_factory=dict)   # the same recordings as 112 px shards
    dev_shards: str = ""                            # held-out shards (dev-split seeds), 224 px
    dev_shards_112: str = ""                        # the same, 112 px
    models: list[str] = field(default_factory=lambda: list(SWEEP_MODELS))  # model settings to sweep (default: all)
    minutes: float = 8.0                            # wall-clock budget of each setting on this box
    timing_steps: int = 12                          # steps of the timing run that sets max_steps
    nproc: int = 2                                  # torchrun ranks (the study's 2 x 8)
    dev_passes: int = 8                  # dev passes per setting
    dev_examples: int = 256              # examples per dev pass
    extra: list[str] = field(default_factory=list)  # train.py overrides of every setting

    def __post_init__(self) -> None:
        require(bool(self.out), "out", "a sweep folder", self.out)
        require(bool(self.data) and set(self.data) == set(self.data_112), "data/data_112",
                "the same data volume names at 224 and 112 px", (self.data, self.data_112))
        require(bool(self.dev_shards) and bool(self.dev_shards_112), "dev_shards/dev_shards_112",
                "held-out shard folders at 224 and 112 px", (self.dev_shards, self.dev_shards_112))
        require(all(m in SWEEP_MODELS for m in self.models), "models", f"names from {list(SWEEP_MODELS)}", self.models)
        require(self.minutes > 0 and self.timing_steps >= 4, "minutes/timing_steps", "> 0 and >= 4",
                (self.minutes, self.timing_steps))
