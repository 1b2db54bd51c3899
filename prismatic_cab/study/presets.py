"""The testbed study's sizes (issue 11), one frozen dataclass per preset, so a run is fully described by its name.

Why presets and not flags: the study is one command whose every stage must be re-runnable and comparable,
so all sizes live here, are validated (errors name the field) and are written resolved to
``DIR/study_config.json`` beside the results. Nothing is defaulted silently: every field of ``StudyPreset``
is required.

``smoke`` -- an integration test, <= 3 minutes on the 2-core lab machine (measured, see the README):
2 tasks (craft:crafting_table, mine:oak_log), 3 noised-expert training episodes per task, 20 steps per
method (global batch 4, one process per training, two trainings at a time), banks of 2 episodes per task
with horizon 60, E1 bootstrap 200, E2 one composite x 1 episode at horizon 60. Its numbers mean nothing.

``full`` -- sized for <= 90 minutes on 2 CPU cores (an estimate from the README's measured speeds; it has
NOT been run yet): 8 tasks (2 per group: craft crafting_table/stick, combat cow/chicken, mine
oak_log/iron_ore, smelt iron_ingot/cooked_beef), 12 training episodes per task with noise 0.1, 1500 steps
per method (2 ranks x 8, about 5 minutes each), banks of 4 episodes per task at the full 600 horizon
(64 episodes, 38,400 frames scored by six methods), E2 on 4 composites whose subtasks are all trained
(oak_log>crafting_table, oak_log>stick, iron_ore>iron_ingot, cow>cooked_beef) x 2 episodes at the full
1800 horizon, bootstrap 2000. Estimated: data 2 min, training 30 min, exports 1 min, banks 6 min,
E1 15 min, E2 12 min, rest 2 min.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

METHODS = ("binary", "hazard", "progress", "signed_distance", "cab_when", "cab")
BPT_METHODS = ("cab_when", "cab")
E1_READOUTS = ("full", "before", "after", "constant", "learnable")


@dataclass(frozen=True)
class StudyPreset:
    name: str
    tasks: tuple[str, ...]            # training and bank tasks
    train_episodes_per_task: int
    train_noise: float                # expert behaviour noise of the training data
    data_seed: int                    # base seed of the training recordings (train seed range)
    max_steps: int                    # optimizer steps, the same for all six methods
    save_interval: int                # checkpoint every this many steps (a stopped training resumes from it)
    global_batch_size: int
    per_device_batch_size: int
    train_nproc: int                  # torchrun ranks per training (1 = a plain process)
    parallel: int                     # trainings / exports / banks run at the same time
    loader_workers: int               # data.num_workers of each training
    bank_episodes_per_task: int
    bank_horizon: int                 # 0 = the paper's T_max (600)
    bank_experts: tuple[str, ...]     # noised experts in the bank behaviour pool, beside the six exports
    bootstrap: int
    e2_composites: tuple[str, ...]
    e2_episodes_per_task: int
    e2_horizon: int                   # 0 = the paper's T_max (1800 for composites)
    workers: int                      # recording / shard / bank worker processes

    def __post_init__(self) -> None:
        def need(ok: bool, field: str, expected: str) -> None:
            if not ok:
                raise ValueError(f"preset {self.name}: {field}: expected {expected}, got {getattr(self, field)!r}")
        need(len(self.tasks) >= 1, "tasks", "at least one testbed task")
        need(self.train_episodes_per_task >= 1, "train_episodes_per_task", "an integer >= 1")
        need(0.0 <= self.train_noise <= 1.0, "train_noise", "a level in [0, 1]")
        need(self.max_steps >= 1, "max_steps", "an integer >= 1")
        need(1 <= self.save_interval <= self.max_steps, "save_interval", "an integer in [1, max_steps]")
        need(self.global_batch_size % (self.per_device_batch_size * self.train_nproc) == 0, "global_batch_size",
             "a multiple of per_device_batch_size x train_nproc")
        need(self.parallel >= 1 and self.workers >= 1, "parallel", "parallel >= 1 and workers >= 1")
        need(self.bank_episodes_per_task >= 1, "bank_episodes_per_task", "an integer >= 1")
        need(self.bank_horizon >= 0 and self.e2_horizon >= 0, "bank_horizon", "horizons >= 0 (0 = T_max)")
        need(self.bootstrap >= 1, "bootstrap", "an integer >= 1")
        need(len(self.e2_composites) >= 1 and all("+" in c for c in self.e2_composites), "e2_composites",
             "composites 'A+B'")
        trained = set(self.tasks)
        need(all(set(c.split("+")) <= trained for c in self.e2_composites), "e2_composites",
             f"composites of trained tasks {sorted(trained)}")
        need(self.e2_episodes_per_task >= 1, "e2_episodes_per_task", "an integer >= 1")

    def to_json(self) -> dict:
        return asdict(self)


PRESETS: dict[str, StudyPreset] = {
    "smoke": StudyPreset(
        name="smoke", tasks=("craft:crafting_table", "mine:oak_log"), train_episodes_per_task=3, train_noise=0.1,
        data_seed=0, max_steps=20, save_interval=20, global_batch_size=4, per_device_batch_size=4, train_nproc=1,
        parallel=2,
        loader_workers=0, bank_episodes_per_task=2, bank_horizon=60, bank_experts=("expert:0.1", "expert:0.4"),
        bootstrap=200, e2_composites=("mine:oak_log+craft:crafting_table",), e2_episodes_per_task=1,
        e2_horizon=60, workers=2),
    "full": StudyPreset(
        name="full", tasks=("craft:crafting_table", "craft:stick", "combat:cow", "combat:chicken", "mine:oak_log",
                            "mine:iron_ore", "smelt:iron_ingot", "smelt:cooked_beef"),
        train_episodes_per_task=12, train_noise=0.1, data_seed=0, max_steps=1500, save_interval=500,
        global_batch_size=16,
        per_device_batch_size=8, train_nproc=2, parallel=1, loader_workers=1, bank_episodes_per_task=4,
        bank_horizon=0, bank_experts=("expert:0.1", "expert:0.4"), bootstrap=2000,
        e2_composites=("mine:oak_log+craft:crafting_table", "mine:oak_log+craft:stick",
                       "mine:iron_ore+smelt:iron_ingot", "combat:cow+smelt:cooked_beef"),
        e2_episodes_per_task=2, e2_horizon=0, workers=2),
}


def get_preset(name: str) -> StudyPreset:
    if name not in PRESETS:
        raise ValueError(f"preset: expected one of {list(PRESETS)}, got {name!r}")
    return PRESETS[name]
