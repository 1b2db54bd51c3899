"""The testbed study's sizes (issue 11), one frozen dataclass per preset, so a run is fully described by its name.

Why presets and not flags: the study is one command whose every stage must be re-runnable and comparable,
so all sizes live here, are validated (errors name the field) and are written resolved to
``DIR/study_config.json`` beside the results. Nothing is defaulted silently: every field of ``StudyPreset``
is required.

``smoke`` -- an integration test, <= 3 minutes on the 2-core lab machine (measured, see the README):
2 tasks (craft:crafting_table, mine:oak_log), 3 noised-expert training episodes per task, a 2-setting
select sweep and 10 steps per training (global batch 4, one process per training, two at a time), banks of
2 episodes per task with horizon 60, E1 bootstrap 200, E2 one composite x 1 episode at horizon 40,
Single-SR on one task, one ablation row (K = 40). Its numbers mean nothing.

``full`` -- issue 18's study, sized for <= 4 hours of the 2-core box: 8 tasks (2 per group: craft
crafting_table/stick, combat cow/chicken, mine oak_log/iron_ore, smelt iron_ingot/cooked_beef); the training recipe
under which this stack's detector and policy did best on held-out banks (docs/results/testbed_sweep.md, sixth and
seventh sessions): the paper's event-centred crops of 96 noise-0.1 expert episodes per task whose lines hold the
expert's intended actions and whose expert acts on what the frames show (``--labels intended --view observable``), the
action targets after t* masked (``--data.post_event_actions false``: those steps still train the completion head), the
vision tower trained, lr 3e-3 (``LEARNING_RECORDINGS`` / ``LEARNING_TRAINING`` / ``POST_EVENT_MASKED``); 6000 steps of
global batch 16 per training (2 ranks x 8, data loaded in each rank's own process, as in the seventh session's rows;
the full run measured 60-75 samples/s this way against 57 for the learn preset's loader worker per rank, a different
config, so no gain is claimed; 6000 and not the published study's 3000 because its dev curves still rose at 3000 and
8 tasks at 3000 steps gave each task half the steps of the 4-task rows that reached test step AUROC 0.84) with 5 dev
passes of 512 held-out examples; cab trained with scheduled sampling p = 0.5 (``CAB_SCHEDULED_SAMPLING``); a
2-setting select sweep of CaB-When on the wide backbone (one frame / a pair of
frames 20 steps apart, ``FULL_SWEEP``; the shards hold 21 context lines for it; the winner's run is the study's
cab_when, its overrides every training's); banks of 12 episodes per task at the full 600 horizon (96 per
split; 48 in the studies published before 2026-12-24, whose F1 CIs were +-11-13 points against the issue's +-10 and
whose dev rule was picked on 29 events) drawn from 6 noised experts (noise 0 .. 0.5) and the six exports; E2 on 4
composites whose subtasks are all trained x 2 episodes at the full 1800 horizon (learned and scripted control);
learned-control Single-SR over the 8 trained tasks x 12 episodes (96 per method: a 95% CI of at most +-10 points),
learned-control actions decoded greedily (BPT tokens sampled); bootstrap 2000. The paper uses 50 episodes per task and
a pretrained 3B model. The bank-shaped data of the earlier ``full`` (full-horizon recordings, no-event
segments, ``window_repeat 8``) is ``learn_bank_like``'s.

``learn`` -- issue 18's "does this stack still learn?" (``study/learn.py``): CaB and the binary baseline on the
testbed configs' backbone, 4 tasks x 64 noised-expert episodes (intended labels, the observable expert), 1500 steps
of 16 at lr 3e-3 (action targets after t* masked, as ``full``) with dev curves, dev/test banks of 6 episodes per
task at T_max, E1 against the constant control, Single-SR of both policies (4 tasks x 8 episodes, greedy actions).
Fields it does not use (E2, select, scripted) are set but never read.

``ablations`` -- ``full`` plus five retrainings of ``cab``: K = 40 / 60, jitter a = 10 / 20, and teacher-forced BPT
inputs (scheduled sampling p = 0, the paper's; the main cab run is the K = 20, a = 0, p = 0.5 row); it shares
``full``'s folder and stages.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

from prismatic_cab.study.runner import listing

METHODS = ("binary", "hazard", "progress", "signed_distance", "cab_when", "cab")
BPT_METHODS = ("cab_when", "cab")
SWEEP_METHOD = "cab_when"   # the select stage sweeps it; its winning run is the study's cab_when run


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
    sweep: tuple[tuple[str, tuple[str, ...]], ...]   # (setting name, train.py overrides) for the select stage
    select_bank_episodes_per_task: int  # per task and selection bank (two dev-split banks of noised experts)
    e2_single_episodes_per_task: int  # learned-control Single-SR ...
    e2_single_tasks: tuple[str, ...]  # ... over these single tasks; () = all 32
    scripted_noise: float             # the scripted expert's noise under scripted control
    dev_episodes_per_task: int        # held-out recordings (dev-split seeds) of the trainings' dev curves
    dev_passes: int                   # dev passes per training (every max_steps // dev_passes steps, and the last)
    dev_examples: int                 # examples per dev pass
    train_extra: tuple[str, ...]      # train.py overrides of every training (e.g. the testbed backbone); () = none
    frame_size: int                   # shard frame size (the backbone's image_size)
    pipeline: str                     # "study": every stage; "learn": CaB + binary, E1 vs the constant control
    ablations: tuple[tuple[str, tuple[str, ...]], ...] = ()   # (row, extra train.py overrides of cab); () = none
    # issue 18's data flags (all off by default = the paper's data): make_demo_data.py / build_shards.py overrides of
    # the training and dev data, and further behaviour-noise levels recorded beside ``train_noise`` (each its own
    # recordings folder, seed data_seed + 1 + i, the same episodes per task)
    record_extra: tuple[str, ...] = ()
    shards_extra: tuple[str, ...] = ()
    extra_train_noise: tuple[float, ...] = ()
    # learned-control E2: actions decoded at their mode (``evaluate.py --greedy_actions``; a How-ON BPT token is still
    # sampled); False = sampled at temperature 1
    e2_greedy_actions: bool = False
    # (method, train.py overrides) of one method's study trainings (and of the ablation rows of ``cab``), after
    # ``train_extra`` and before the select winner's and an ablation row's overrides, so those win; the sweep method
    # is not allowed here (its study run is the select stage's winning run); () = none
    method_train_extra: tuple[tuple[str, tuple[str, ...]], ...] = ()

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
        names = [name for name, _ in self.sweep]
        need(len(names) >= 1 and len(set(names)) == len(names) and all(n.isidentifier() for n in names), "sweep",
             "distinct setting names (identifiers), each with its train.py overrides")
        need(all(len(args) % 2 == 0 and all(a.startswith("--") for a in args[::2]) for _, args in self.sweep),
             "sweep", "overrides as '--field', 'value' pairs")
        need(self.select_bank_episodes_per_task >= 1, "select_bank_episodes_per_task", "an integer >= 1")
        need(self.e2_single_episodes_per_task >= 1, "e2_single_episodes_per_task", "an integer >= 1")
        need(0.0 <= self.scripted_noise <= 1.0, "scripted_noise", "a level in [0, 1]")
        need(self.dev_episodes_per_task >= 1, "dev_episodes_per_task", "an integer >= 1")
        need(1 <= self.dev_passes <= self.max_steps, "dev_passes", "an integer in [1, max_steps]")
        need(self.dev_examples >= 1, "dev_examples", "an integer >= 1")
        need(self.frame_size >= 16, "frame_size", "an integer >= 16 (the backbone's image_size)")
        need(self.pipeline in ("study", "learn"), "pipeline", "'study' or 'learn'")
        need(len(self.train_extra) % 2 == 0 and all(a.startswith("--") for a in self.train_extra[::2]),
             "train_extra", "overrides as '--field', 'value' pairs")
        for name in ("record_extra", "shards_extra"):
            extra = getattr(self, name)
            need(len(extra) % 2 == 0 and all(a.startswith("--") for a in extra[::2]), name,
                 "overrides as '--field', 'value' pairs")
        need(all(0.0 <= x <= 1.0 for x in self.extra_train_noise), "extra_train_noise", "levels in [0, 1]")
        need(isinstance(self.e2_greedy_actions, bool), "e2_greedy_actions", "True or False")
        shards = dict(zip(self.shards_extra[::2], self.shards_extra[1::2]))
        need("--crop.negatives_per_recording" not in shards or shards.get("--tasks") == listing(self.tasks),
             "shards_extra", f"'--tasks' = the preset's tasks {list(self.tasks)} beside --crop.negatives_per_recording "
             "(no-event segments of untrained tasks would be trained on)")
        extra_methods = [m for m, _ in self.method_train_extra]
        need(len(set(extra_methods)) == len(extra_methods) and set(extra_methods) <= set(METHODS) - {SWEEP_METHOD},
             "method_train_extra", f"distinct methods of {[m for m in METHODS if m != SWEEP_METHOD]} (the sweep "
             f"method {SWEEP_METHOD}'s study run is the select stage's)")
        need(all(len(a) % 2 == 0 and all(x.startswith("--") for x in a[::2]) for _, a in self.method_train_extra),
             "method_train_extra", "overrides as '--field', 'value' pairs")
        rows = [row for row, _ in self.ablations]
        need(len(set(rows)) == len(rows) and all(r.isidentifier() and r != "main" for r in rows), "ablations",
             "distinct row names (identifiers other than 'main', the main cab run)")
        need(all(len(a) % 2 == 0 and all(x.startswith("--") for x in a[::2]) for _, a in self.ablations),
             "ablations", "overrides as '--field', 'value' pairs")

    def to_json(self) -> dict:
        return asdict(self)

    def train_extra_of(self, method: str) -> tuple[str, ...]:
        """``method``'s own train.py overrides (``method_train_extra``); () for a method without any."""
        return next((args for m, args in self.method_train_extra if m == method), ())


#: the select stage's settings of the sweep method (CaB-When), both on ``paligemma-tiny-wide`` (twice the tiny
#: width; on the twelfth session's 4-task acting rows it lifted greedy Single-SR 19/64 -> 30/64 at equal steps, and
#: the thirteenth session's select stage chose it over tiny, which tied on dev AP and lost acting): one frame
#: (``ACTING_TRAINING``) against a pair of frames 20 steps apart (``--model.frame_spacing 20``). On the seventeenth
#: session's rebuilt data the spaced pair lifted test step AUROC 0.748 -> 0.835 over a contiguous pair (paired +0.087
#: [+0.056, +0.116]) at the same samples/s, and its greedy Single-SR (29.2%) is not below the one-frame study's
#: (27.1%); the select stage decides between one frame and the spaced pair by dev step AP
#: (docs/results/testbed_sweep.md). The spacing is the BPT window's half-width (K = 20): a pair 40 apart ranked at
#: 0.702, below the contiguous pair. The setting's overrides come after ``train_extra``, so they win.
FULL_SWEEP = (
    ("wide", ("--model.backbone.type", "paligemma-tiny-wide")),
    ("wide_fs20", ("--model.backbone.type", "paligemma-tiny-wide", "--model.num_frames", "2",
                   "--model.frame_spacing", "20")),
)
#: 21 stored lines before each crop's first decision step: the history of a pair 20 steps apart (``(F - 1) S + 1``,
#: ``data/frame_history.py``); the decision steps, and so the examples of a one-frame training, are unchanged
SPACED_PAIR_CONTEXT = ("--crop.context_frames", "21")
#: the study's 8 tasks, 2 per group
FULL_TASKS = ("craft:crafting_table", "craft:stick", "combat:cow", "combat:chicken", "mine:oak_log", "mine:iron_ore",
              "smelt:iron_ingot", "smelt:cooked_beef")
#: noised experts of the banks' behaviour pool beside the six exports: 6 of 12 draws (an equal mixture of experts and
#: policies). Measured on the published study's exports (docs/results/testbed_sweep/full8/pool/): with noise 0 .. 0.5
#: the banks hold 58% events (always-fire F1 73.7) against 71% (82.9) for the earlier 9 levels 0 .. 0.4 + the exports
#: -- nearer the paper's "about half the episodes succeed"
FULL_BANK_EXPERTS = tuple(f"expert:{k / 10:g}" for k in range(6))    # noise 0, 0.1, ..., 0.5
#: issue 18's data flags, shaped like a bank: every recording runs the full 600 steps (the post-event stretch a
#: bank scores), decision steps over the whole episode, and a recording without an event of the built tasks
#: kept as 4 "no event" segments (shards built for the preset's tasks only)
BANK_LIKE_RECORDINGS = ("--full_horizon", "true")


def bank_like_shards(tasks: tuple[str, ...]) -> tuple[str, ...]:
    """build_shards.py overrides of bank-shaped training data for ``tasks``."""
    return ("--crop.pre_event", "600", "--crop.post_buffer", "600", "--crop.negatives_per_recording", "4",
            "--tasks", listing(tasks))


#: issue 18's behaviour-cloning recipe (docs/results/testbed_sweep.md, "The policy acts"): the lines of a noised
#: expert hold the expert's own action where the noise acted (``--labels intended``: the noise's random actions are
#: not targets; neutral at noise 0.1 by its own ablation row, kept for the noise-0.4 recordings whose label entropy it
#: cuts 2.21 -> 0.83 nats), a learning rate 10x the configs' 3e-4 (at 3e-4 the action head stayed the constant
#: predictor for 1,000 steps) and the vision tower trained (a frozen random tower is a random projection)
LEARNING_RECORDINGS = ("--labels", "intended")
#: the expert acts on what its frames show (``make_demo_data.py --view observable``: no target it cannot see), so
#: its actions can be read from the frames (docs/results/testbed_sweep.md, fifth session)
OBSERVABLE_RECORDINGS = ("--view", "observable")
#: the action targets of the steps after t* masked (the crops' post-event stretch outnumbered a craft episode's
#: t = 0 inventory-opening examples 24:1; docs/results/testbed_sweep.md, seventh session); the completion head still
#: trains on those steps
POST_EVENT_MASKED = ("--data.post_event_actions", "false")
LEARNING_RATE = ("--optimizer.lr", "0.003")
LEARNING_TRAINING = (*LEARNING_RATE, "--model.freeze_vision", "false")
#: issue 18's acting levers (docs/results/testbed_sweep.md, eleventh and twelfth sessions): one frame, and every
#: task's examples listed round(largest task's / its own) times -- the short GUI crops of craft and smelt were 10% of
#: the draws, and the 4-task policy then never clicked in a GUI (task balance: craft 0 -> 12 of 16 at equal steps)
ACTING_TRAINING = ("--model.num_frames", "1", "--data.task_balance", "true")
#: CaB (How-ON) feeds the BPT token of the step before into each chunk position: teacher-forced, positions 1-5 learn
#: to copy it (BPT loss 0.06) and in deployment copy their own sampled token, one wrong phase carried through the
#: chunk (exposure bias). On the eighteenth session's study banks cab trained with p = 0.5 of those inputs sampled
#: from the model scored deployed F1 78.9 against 57.1, paired +21.7 [+7.6, +36.8], as high as the teacher-free
#: chunk position 0 (79.5) (docs/results/testbed_sweep.md, nineteenth session). Off in the paper; a flag here.
CAB_SCHEDULED_SAMPLING = ("cab", ("--model.completion.scheduled_sampling", "0.5"))
#: the fovea frame layout (``build_shards.py --frame_layout fovea``): the bottom half of each frame holds the source
#: pixels around the crosshair, or the GUI cursor, one for one -- what a click on a slot has to read
FOVEA_SHARDS = ("--frame_layout", "fovea", "--fovea_source_width", "224")


PRESETS: dict[str, StudyPreset] = {
    "smoke": StudyPreset(
        name="smoke", tasks=("craft:crafting_table", "mine:oak_log"), train_episodes_per_task=3, train_noise=0.1,
        data_seed=0, max_steps=10, save_interval=10, global_batch_size=4, per_device_batch_size=4, train_nproc=1,
        parallel=2,
        loader_workers=0, bank_episodes_per_task=2, bank_horizon=60, bank_experts=("expert:0.1", "expert:0.4"),
        bootstrap=200, e2_composites=("mine:oak_log+craft:crafting_table",), e2_episodes_per_task=1,
        e2_horizon=40, workers=2,
        sweep=(("frozen", ("--model.freeze_vision", "true")), ("trained", ("--model.freeze_vision", "false"))),
        select_bank_episodes_per_task=1, e2_single_episodes_per_task=1, e2_single_tasks=("mine:oak_log",),
        scripted_noise=0.1, dev_episodes_per_task=1, dev_passes=2, dev_examples=16, train_extra=(), frame_size=224,
        pipeline="study", e2_greedy_actions=True,
        ablations=(("K40", ("--model.completion.K", "40")),)),
    "full": StudyPreset(
        name="full", tasks=FULL_TASKS,
        train_episodes_per_task=96, train_noise=0.1, data_seed=0, max_steps=6000, save_interval=1000,
        global_batch_size=16,
        per_device_batch_size=8, train_nproc=2, parallel=1, loader_workers=0, bank_episodes_per_task=12,
        bank_horizon=0, bank_experts=FULL_BANK_EXPERTS, bootstrap=2000,
        e2_composites=("mine:oak_log+craft:crafting_table", "mine:oak_log+craft:stick",
                       "mine:iron_ore+smelt:iron_ingot", "combat:cow+smelt:cooked_beef"),
        e2_episodes_per_task=2, e2_horizon=0, workers=2, sweep=FULL_SWEEP, select_bank_episodes_per_task=2,
        e2_single_episodes_per_task=12, e2_single_tasks=FULL_TASKS, scripted_noise=0.1, dev_episodes_per_task=8,
        dev_passes=5, dev_examples=512, train_extra=(*LEARNING_TRAINING, *POST_EVENT_MASKED, *ACTING_TRAINING),
        frame_size=224, pipeline="study", record_extra=LEARNING_RECORDINGS + OBSERVABLE_RECORDINGS,
        shards_extra=(*FOVEA_SHARDS, *SPACED_PAIR_CONTEXT), e2_greedy_actions=True,
        method_train_extra=(CAB_SCHEDULED_SAMPLING,)),
}


#: issue 18's quick check (``study/learn.py``): CaB and binary, one task per group, dev curves, banks of noised experts
#: + the two policies, E1 against the constant control and the two policies' Single-SR (4 tasks x 8 episodes, actions
#: greedy); sized for <= 30 minutes of the 2-core box (README for the measured time). The backbone is the sweep's
#: choice at equal minutes (``vla_scripts/sweep_testbed.py``: the tiny model with 4x the data beat the testbed
#: backbone there); ``paligemma-testbed`` is ``("--model.backbone.type", "paligemma-testbed")`` with
#: ``frame_size=112``. The training recipe is the ``full`` preset's without its acting levers (``ACTING_TRAINING``,
#: ``FOVEA_SHARDS``, the wide backbone: this preset answers "does it still detect?" in its time):
#: ``LEARNING_RECORDINGS`` + ``OBSERVABLE_RECORDINGS``, ``LEARNING_TRAINING`` + ``POST_EVENT_MASKED``, data loaded in
#: the trainer processes (``loader_workers`` 0).
PRESETS["learn"] = StudyPreset(
    name="learn", tasks=("craft:crafting_table", "combat:cow", "mine:oak_log", "smelt:cooked_beef"),
    train_episodes_per_task=64, train_noise=0.1, data_seed=0, max_steps=1500, save_interval=500, global_batch_size=16,
    per_device_batch_size=8, train_nproc=2, parallel=1, loader_workers=0, bank_episodes_per_task=6, bank_horizon=0,
    bank_experts=("expert:0.1", "expert:0.4"), bootstrap=1000, e2_composites=("mine:oak_log+craft:crafting_table",),
    e2_episodes_per_task=1, e2_horizon=0, workers=2, sweep=(("testbed", ()),), select_bank_episodes_per_task=1,
    e2_single_episodes_per_task=8, e2_single_tasks=("craft:crafting_table", "combat:cow", "mine:oak_log",
                                                    "smelt:cooked_beef"),
    scripted_noise=0.1, dev_episodes_per_task=6, dev_passes=6, dev_examples=256,
    train_extra=(*LEARNING_TRAINING, *POST_EVENT_MASKED), frame_size=224, pipeline="learn",
    record_extra=LEARNING_RECORDINGS + OBSERVABLE_RECORDINGS, e2_greedy_actions=True)


#: issue 18's data lever as its own row: training and dev data shaped like the evaluation banks -- every episode
#: recorded for the full 600 steps (the post-event stretch a bank scores), decision steps over the whole episode
#: (pre_event / post_buffer 600), noise levels 0.1 and 0.4 (the banks' expert pool; 0.4 fails often) and the
#: failures kept as "no event" segments for each of the preset's tasks (shards built for those tasks only; the default
#: builds every registered task's events). Half the episodes per level so the data stage stays short. Its recipe stays
#: the one it was measured with (docs/results/testbed_sweep.md): privileged expert, action targets after t* trained,
#: one loader worker per rank.
PRESETS["learn_bank_like"] = replace(
    PRESETS["learn"], name="learn_bank_like", train_episodes_per_task=32, extra_train_noise=(0.4,),
    dev_episodes_per_task=4, record_extra=BANK_LIKE_RECORDINGS + LEARNING_RECORDINGS,
    shards_extra=bank_like_shards(PRESETS["learn"].tasks), train_extra=LEARNING_TRAINING, loader_workers=1)


#: the paper's ablations (ii) K in {20, 40, 60} and (iii) jitter a in {0, 10, 20} (20 and 0 are the main cab run),
#: and issue 11's scheduled-sampling row: the main cab run of ``full`` samples its earlier BPT inputs from the model
#: with probability 0.5 (``CAB_SCHEDULED_SAMPLING``), so the row is the paper's teacher-forced p = 0
ABLATION_ROWS = (
    ("K40", ("--model.completion.K", "40")),
    ("K60", ("--model.completion.K", "60")),
    ("jitter10", ("--data.t_star_jitter", "10")),
    ("jitter20", ("--data.t_star_jitter", "20")),
    ("teacher_forced", ("--model.completion.scheduled_sampling", "0")),
)
PRESETS["ablations"] = replace(PRESETS["full"], name="ablations", ablations=ABLATION_ROWS)


def same_study(a: dict, b: dict) -> bool:
    """Two resolved presets may share a study folder: equal but for the name and the ablation rows."""
    strip = ("name", "ablations")
    return {k: v for k, v in a.items() if k not in strip} == {k: v for k, v in b.items() if k not in strip}


def get_preset(name: str) -> StudyPreset:
    if name not in PRESETS:
        raise ValueError(f"preset: expected one of {list(PRESETS)}, got {name!r}")
    return PRESETS[name]
