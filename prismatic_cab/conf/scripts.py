"""Configs of the entry points in ``vla_scripts/`` (but the benchmarks: ``conf.bench``): defined here, in the package,
so they are unit-tested and every script parses its config the same way (``conf.experiment.parse_cli``).

Every field carries an inline comment: draccus prints it as the field's ``--help`` text
(``tests/test_script_help.py`` checks that every script's help names every field with a meaning).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from prismatic_cab.conf.bench import REPO_ROOT
from prismatic_cab.conf.experiment import ExperimentConfig
from prismatic_cab.conf.training import TrainConfig
from prismatic_cab.conf.validation import require, require_choice

#: the scripted expert's views (``sim.experts.base.VIEWS``) and what a recording's lines hold
#: (``sim.demo_data.LABELS``), checked here without importing the simulator (a test keeps them equal)
EXPERT_VIEWS = ("privileged", "observable")
RECORDING_LABELS = ("executed", "intended", "steady")


@dataclass
class StudyCliConfig:
    """``vla_scripts/run_study.py``: which preset to run, where, and where to publish its report."""

    preset: str = ""                     # study sizes: a preset of prismatic_cab.study.presets (smoke, full, ...)
    out: str = ""                        # study folder (stages resume from its done markers)
    publish: str = ""                    # also copy report.md and the files it links to here (docs/results/x.md)
    levers: str = ""                     # a lever ledger for the report (docs/results/testbed_levers.jsonl)

    def __post_init__(self) -> None:
        require(bool(self.preset), "preset", "a study preset (--preset smoke | full | ablations | learn ...)",
                self.preset)
        require(bool(self.out), "out", "a study folder", self.out)


@dataclass
class BuildBankConfig:
    """``vla_scripts/build_bank.py``: roll out, index or seal an E1 rollout bank."""

    out: str = ""                         # the bank folder (bank.json, recordings)
    split: str = "dev"                    # dev | test
    episodes_per_task: int = 10           # episodes rolled out per task (spread over the behaviour pool)
    tasks: list[str] = field(default_factory=list)      # empty = every testbed single task
    # behaviour pool, one drawn per episode: expert:EPS (the scripted expert, noise EPS) | export:FOLDER
    behaviour: list[str] = field(default_factory=lambda: ["expert:0.0", "expert:0.3", "expert:0.6"])
    workers: int = 1                      # parallel rollout processes
    seed: int = 0                         # base seed (episode seeds stay in the split's own range)
    stride: int = 4                       # query stride of export behaviours
    batch_size: int = 8                   # export behaviours: episodes per policy call
    horizon: int = 0                      # 0 = T_max (600 single / 1800 composite); shorter for smoke runs only
    index_recordings: bool = False        # index the VPT recordings already in --out instead of rolling out
    seal: bool = False                    # seal the bank.json already in --out (hand-written or edited) as it stands

    def __post_init__(self) -> None:
        require(bool(self.out), "out", "an output folder", self.out)
        require_choice(self.split, "split", ("dev", "test"))
        require(self.episodes_per_task >= 1, "episodes_per_task", "an integer >= 1", self.episodes_per_task)
        require(self.workers >= 1, "workers", "an integer >= 1", self.workers)
        require(self.seed >= 0, "seed", "an integer >= 0", self.seed)
        require(not (self.seal and self.index_recordings), "seal", "false with --index_recordings true (indexing "
                "seals the bank it writes)", self.seal)


#: what a DAgger recording's lines hold: the labelling expert's actions, or the policy's executed ones
DAGGER_LABELS = ("expert", "executed")


# --- vla_scripts/record_dagger.py ---------------------------------------------------------------------------------
@dataclass
class RecordDaggerConfig:
    """``vla_scripts/record_dagger.py``: a trained policy's own episodes, labelled by the scripted expert."""

    out: str = ""                         # the recordings folder (VPT mp4 + jsonl, sidecars, dagger.json)
    export: str = ""                      # the export folder whose policy acts
    tasks: list[str] = field(default_factory=list)      # single tasks to roll out (required)
    episodes_per_task: int = 16           # episodes per task
    seed: int = 100                       # base seed in the train range: one the training data does not use
    expert_share: float = 0.0             # per step, execute the expert's label instead (DAgger's beta)
    label_noise: float = 0.0              # behaviour noise of the labelling expert (0 = its best answer)
    horizon: int = 0                      # 0 = T_max (600); shorter for smoke runs only
    stride: int = 4                       # the policy's query stride (the deployed one)
    batch_size: int = 8                   # episodes per policy call
    greedy: bool = False                  # argmax the policy's tokens instead of sampling
    greedy_actions: bool = False          # argmax the actions only (a How-ON BPT token still sampled)
    view: str = "privileged"              # privileged | observable: the labelling expert's view (make_demo_data)
    labels: str = "expert"                # expert: lines hold the expert's labels; executed: the policy's own actions

    def __post_init__(self) -> None:
        require(bool(self.out), "out", "an output folder", self.out)
        require(bool(self.export), "export", "an export folder", self.export)
        require_choice(self.view, "view", EXPERT_VIEWS)
        require_choice(self.labels, "labels", DAGGER_LABELS)
        require(self.labels == "expert" or self.expert_share == 0.0, "expert_share",
                "0 with labels 'executed' (no expert acts)", self.expert_share)
        require(bool(self.tasks), "tasks", "one or more single tasks", self.tasks)
        require(self.episodes_per_task >= 1, "episodes_per_task", "an integer >= 1", self.episodes_per_task)
        require(self.seed >= 0, "seed", "an integer >= 0", self.seed)
        require(0.0 <= self.expert_share <= 1.0, "expert_share", "a share in [0, 1]", self.expert_share)
        require(0.0 <= self.label_noise <= 1.0, "label_noise", "a level in [0, 1]", self.label_noise)
        require(self.horizon >= 0, "horizon", "an integer >= 0 (0 = T_max)", self.horizon)


# --- vla_scripts/export.py ----------------------------------------------------------------------------------------
@dataclass
class ExportConfig:
    checkpoint: str = ""                 # a checkpoint folder (step-NNNNNN) or its run's checkpoints/latest (or URL)
    out: str = ""                        # export folder (model.safetensors, config.json, manifest.json)

    def __post_init__(self) -> None:
        require(bool(self.checkpoint), "checkpoint", "a checkpoint folder", self.checkpoint)
        require(bool(self.out), "out", "an output folder", self.out)


# --- vla_scripts/inspect_model.py ---------------------------------------------------------------------------------
@dataclass
class InspectConfig(TrainConfig):
    world_size: int = 1                  # ranks the memory plan assumes


# --- vla_scripts/make_demo_data.py --------------------------------------------------------------------------------
@dataclass
class DemoDataConfig:
    out: str = ""                        # output folder of recordings
    episodes_per_task: int = 8           # expert episodes recorded per task
    seed: int = 0                        # base seed of the split's seed range
    tasks: list[str] = field(default_factory=list)  # task ids; empty = the demo's default four
    workers: int = 1                     # parallel processes
    noise: float = 0.0                   # expert behaviour-noise level in [0, 1]; 0 = noiseless (as before)
    split: str = "train"                 # train | dev: which seed range (dev: held-out shards for the dev curves)
    full_horizon: bool = False           # record all 600 steps (the expert idles after success, as in a bank)
    labels: str = "executed"             # executed | intended (a noised line holds what the expert meant, DART) |
    #                                      steady (every line: what it meant, without its motion jitter)
    view: str = "privileged"             # privileged | observable: the expert acts only on what the frames show

    def __post_init__(self) -> None:
        require(bool(self.out), "out", "an output folder", self.out)
        require(self.episodes_per_task >= 1, "episodes_per_task", "an integer >= 1", self.episodes_per_task)
        require(self.workers >= 1, "workers", "an integer >= 1", self.workers)
        require(0.0 <= self.noise <= 1.0, "noise", "a behaviour-noise level in [0, 1]", self.noise)
        require(self.split in ("train", "dev"), "split", "one of ['train', 'dev']", self.split)
        require_choice(self.labels, "labels", RECORDING_LABELS)
        require_choice(self.view, "view", EXPERT_VIEWS)


# --- vla_scripts/plot_metrics.py ----------------------------------------------------------------------------------
@dataclass
class PlotConfig:
    run_dirs: list[str] = field(default_factory=list)  # training run dirs (each with a metrics.jsonl)
    names: list[str] = field(default_factory=list)     # legend names (default: the run dirs' folder names)
    out: str = ""                        # PNG path (default: RUN_DIR/curves.png for one run, else required)
    x: str = "step"                      # step | minutes (the training loop's own clock, dev passes included)
    title: str = ""                      # figure title ("" = none)

    def __post_init__(self) -> None:
        require(bool(self.run_dirs), "run_dirs", "one or more training run dirs", self.run_dirs)
        require(not self.names or len(self.names) == len(self.run_dirs), "names", "one name per run dir",
                self.names)
        require(bool(self.out) or len(self.run_dirs) == 1, "out", "a PNG path when plotting several runs", self.out)
        require_choice(self.x, "x", ("step", "minutes"))


# --- vla_scripts/run_demo.py --------------------------------------------------------------------------------------
@dataclass
class DemoConfig:
    out: str = "runs/demo"               # recordings/, shards/, train/, export/ go here
    nproc: int = 2                       # torchrun ranks
    max_steps: int = 150                 # training optimizer steps
    episodes_per_task: int = 8           # recorded expert episodes per task
    model_config: str = str(REPO_ROOT / "configs" / "cab_tiny.yaml")  # the experiment config to train
    eval_episodes_per_task: int = 2      # per bank split and task (the paper: 50)
    eval_horizon: int = 120              # steps per evaluation episode (the paper's T_max: 600 / 1800)


# --- vla_scripts/score_regions.py ---------------------------------------------------------------------------------
@dataclass
class ScoreRegionsConfig:
    scores: str = ""                     # an E1 score file (JSON lines, .jsonl or .jsonl.gz)
    methods: list[str] = field(default_factory=list)  # methods to report; empty = every method in the file
    by_task: bool = False                # also one line per (method, task): a global theta meets every task's scale
    bank: str = ""                       # the scores' bank: also split the no-event steps by behaviour kind and group

    def __post_init__(self) -> None:
        require(bool(self.scores), "scores", "an E1 score file", self.scores)


# --- vla_scripts/smoke.py -----------------------------------------------------------------------------------------
@dataclass
class SmokeConfig(ExperimentConfig):
    steps: int = 30                      # optimizer steps on the synthetic batches
    batch_size: int = 4                  # examples per synthetic batch
    num_batches: int = 2                 # distinct synthetic batches cycled through
    lr: float = 1e-3                     # learning rate
    run_dir: str = "runs/smoke"          # where smoke.json is written


# --- vla_scripts/eval_experts.py ----------------------------------------------------------------------------------
@dataclass
class EvalExpertsConfig:
    seeds: int = 50                      # episodes per task (seeds 10000..)
    horizon: int = 600                   # single tasks
    composite_horizon: int = 1800        # composite tasks
    tasks: list[str] = field(default_factory=lambda: _sim_tasks()[0])  # single tasks to evaluate (default: all)
    composites: list[str] = field(default_factory=lambda: _sim_tasks()[1])   # composites "A>B" (default: all)
    noise: float = 0.0                   # expert behaviour-noise level in [0, 1]
    workers: int = 1                     # parallel processes


# --- vla_scripts/compare_outputs.py -------------------------------------------------------------------------------
@dataclass
class CompareOutputsConfig:
    before: str = ""                     # the folder written by the old code
    after: str = ""                      # the folder written by the new code, same command

    def __post_init__(self) -> None:
        require(bool(self.before) and bool(self.after), "before/after", "two output folders", (self.before,
                                                                                                self.after))


def _sim_tasks() -> tuple[list[str], list[str]]:
    """The testbed's task ids and its composites as ``A>B`` (imported only when a default is built)."""
    from prismatic_cab.sim import COMPOSITES, TASKS

    return list(TASKS), [">".join(k) for k in COMPOSITES]
