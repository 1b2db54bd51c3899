"""The study's stages up to the report (issue 11): each body returns its commands and a summary for its marker.

Why one module of thin bodies: every stage is a call of a real entrypoint (``train.py``, ``export.py``,
``build_bank.py``, ``evaluate.py``) with the preset's sizes, so what a stage did can be re-run by hand
from its marker; the only logic here is choosing inputs (the selected setting, the audit episodes).
Summaries that other stages or the report read back are typed here (``TrainRun``, ``SelectionChoice``); the
E1 and E2 results they read are ``eval.core.results.E1Results`` and ``eval.closed_loop.e2_types.E2Results``.
"""

from __future__ import annotations

import json
import random
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from prismatic_cab.eval.core.results import CONSTANT_CONTROL, E1Results, MethodId, require_fields
from prismatic_cab.eval.core.scores_io import group_by_method, read_scores, write_scores
from prismatic_cab.eval.core.switching import BPT_READOUTS
from prismatic_cab.study.presets import BPT_METHODS, METHODS, SWEEP_METHOD, StudyPreset
from prismatic_cab.study.runner import CONFIGS, PY, SCRIPTS, THREADS, StageError, listing, run_commands
from prismatic_cab.study.summaries import AuditSummary, BankSplit, GroupEventRate, SingleSRSummary
from prismatic_cab.util.io import atomic_write_text


@dataclass(frozen=True)
class TrainRun:
    """One finished training in a stage's summary: its run dir, last step and log values, and its metrics file."""

    run_dir: str
    step: int | None
    loss: float | None
    samples_per_s: float | None
    bpt_accuracy: float | None
    wall_seconds: float | None
    metrics: str

    FIELDS = ("run_dir", "step", "loss", "samples_per_s", "bpt_accuracy", "wall_seconds", "metrics")

    @classmethod
    def of(cls, run_dir: Path) -> TrainRun:
        """From the run's ``.done`` marker (train.py's last summary line)."""
        summary = json.loads((run_dir / ".done").read_text())["summary"]
        last = summary.get("last", {})
        return cls(str(run_dir), summary.get("step"), last.get("loss"), last.get("samples_per_s"),
                   last.get("bpt_accuracy"), summary.get("wall_seconds"), str(run_dir / "metrics.jsonl"))

    def to_json(self) -> dict:
        return {k: getattr(self, k) for k in self.FIELDS}

    @classmethod
    def from_json(cls, d: object, where: str) -> TrainRun:
        d = require_fields(d, cls.FIELDS, where, StageError)
        return cls(*(d[k] for k in cls.FIELDS))


@dataclass(frozen=True)
class SettingScore:
    """One sweep setting's detection on selection bank 2 (its full readout's E1 row).

    ``step_ap_minus_first``: this setting's step AP minus the first setting's on the same resampled episodes
    (``{"diff", "ci"}``; None for the first setting), so a pick by point AP can be told apart from a tie.
    """

    step_ap: float | None
    step_ap_ci: list | None
    step_auroc: float | None
    oneshot_f1: float | None
    oneshot_f1_ci: list | None
    f1: float | None
    ci: list | None
    dev_f1: float | None
    step_ap_minus_first: dict | None

    FIELDS = ("step_ap", "step_ap_ci", "step_auroc", "oneshot_f1", "oneshot_f1_ci", "f1", "ci", "dev_f1",
              "step_ap_minus_first")

    @classmethod
    def of(cls, results: E1Results, setting: str, first: str) -> SettingScore:
        row = results.row(MethodId(setting, "full"))
        return cls(row.test.step_ap, row.ci_of("step_ap"), row.test.step_auroc, row.test.oneshot.f1,
                   row.ci_of("oneshot_f1"), row.test.f1, row.ci_of("f1"), row.dev.get("f1"),
                   None if setting == first else minus_first(results, setting, first))

    def decided_against_first(self) -> bool | None:
        """Whether the paired CI of the AP difference to the first setting excludes 0 (None: no CI)."""
        ci = (self.step_ap_minus_first or {}).get("ci")
        if not ci or ci[0] is None or ci[1] is None:
            return None
        return ci[0] > 0 or ci[1] < 0

    def to_json(self) -> dict:
        return {k: getattr(self, k) for k in self.FIELDS}

    @classmethod
    def from_json(cls, d: object, where: str) -> SettingScore:
        d = require_fields(d, cls.FIELDS, where, StageError)
        return cls(*(d[k] for k in cls.FIELDS))


def minus_first(results: E1Results, setting: str, first: str) -> dict:
    """``setting``'s paired step AP difference to ``first`` from E1 results whose reference is ``first``'s full row
    (those hold first - setting: the sign and the CI's ends flip)."""
    if results.reference != str(MethodId(first, "full")):
        raise StageError(f"select: the E1 reference is {results.reference!r}, expected the first setting's "
                         f"{MethodId(first, 'full')} (the paired AP differences are against it)")
    d = results.paired_of(MethodId(setting, "full"))["step_ap"]
    lo, hi = d["ci"]
    return {"diff": None if d["diff"] is None else -d["diff"],
            "ci": [None if hi is None else -hi, None if lo is None else -lo]}


@dataclass(frozen=True)
class SelectionChoice:
    """``select/choice.json`` (the select stage's summary): the winning setting, why, and every setting's scores."""

    setting: str
    overrides: list[str]
    method: str
    by: str
    always_fire_f1: float
    base_rate: float
    f1: dict[str, SettingScore]   # setting -> its scores
    training: dict                # setting -> its training run (``train_all``)

    FIELDS = ("setting", "overrides", "method", "by", "always_fire_f1", "base_rate", "f1", "training")

    def to_json(self) -> dict:
        out = {k: getattr(self, k) for k in self.FIELDS}
        out["f1"] = {name: score.to_json() for name, score in self.f1.items()}
        return out

    @classmethod
    def from_json(cls, d: object, where: str) -> SelectionChoice:
        d = require_fields(d, cls.FIELDS, where, StageError)
        values = {k: d[k] for k in cls.FIELDS}
        values["f1"] = {n: SettingScore.from_json(v, f"{where}: f1.{n}") for n, v in d["f1"].items()}
        return cls(**values)


def run_marked(stage: str, out: Path, key: str, cmd: list[str]) -> dict:
    """Run one command of a stage unless ``DIR/<stage>/<key>.done`` holds its result already.

    Why: the data stage's recordings take most of an hour each at the ``full`` preset's size, and a study stopped
    while it builds shards would otherwise record every episode again. The marker keeps the command as run, less
    the interpreter and the script's folder (a rerun from another checkout is the same command); a marker of
    another command is refused, since its folder holds that command's output.
    """
    marker, as_run = out / stage / f"{key}.done", [Path(cmd[1]).name, *cmd[2:]]
    if marker.exists():
        saved = json.loads(marker.read_text())
        if saved["command"] != as_run:
            raise StageError(f"{marker}: holds the result of another command ({' '.join(saved['command'])}), "
                             f"not of '{' '.join(as_run)}'; remove it (and what it made) to run this one")
        print(f"   [{stage}] {key}: done, skipped", flush=True)
        return saved["result"]
    result = run_commands(stage, out, [(key, cmd)], 1)[key]
    atomic_write_text(marker, json.dumps({"command": as_run, "result": result}))
    return result


def stage_data(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    """Training recordings and shards, and the held-out dev shards (dev-split seeds) of the trainings' dev curves.
    Further noise levels (``extra_train_noise``) are recorded into sub-folders the shard build reads with the rest."""
    cmds, summary = [], {}
    for name, split, episodes in (("", "train", p.train_episodes_per_task), ("dev_", "dev", p.dev_episodes_per_task)):
        rec, shards = out / "data" / f"{name}recordings", out / "data" / f"{name}shards"
        levels = [(rec, p.data_seed, p.train_noise)] + [(rec / f"noise{x}", p.data_seed + 1 + i, x)
                                                        for i, x in enumerate(p.extra_train_noise)]
        for folder, seed, noise in levels:
            c1 = [PY, str(SCRIPTS / "make_demo_data.py"), "--out", str(folder), "--episodes_per_task", str(episodes),
                  "--seed", str(seed), "--tasks", listing(p.tasks), "--workers", str(p.workers),
                  "--noise", str(noise), "--split", split, *p.record_extra]
            key = f"{name}recordings" + ("" if folder == rec else f"_{folder.name}")
            summary[key] = run_marked("data", out, key, c1)
            cmds.append(c1)
        c2 = [PY, str(SCRIPTS / "build_shards.py"), "--input", str(rec), "--output", str(shards),
              "--workers", str(p.workers), "--frame_size", str(p.frame_size), "--overwrite", "true", *p.shards_extra]
        built = run_marked("data", out, f"{name}shards", c2)
        cmds.append(c2)
        summary[f"{name}shards"] = {k: built.get(k) for k in ("events", "segments_per_split", "events_per_group")}
    return cmds, summary


def chosen_setting(out: Path, p: StudyPreset) -> tuple[str, tuple[str, ...]]:
    """The select stage's winner (name, train.py overrides); every training of the study uses its overrides."""
    path = out / "select" / "choice.json"
    if not path.exists():
        raise StageError(f"{path} is missing: the select stage must finish before the trainings")
    name = SelectionChoice.from_json(json.loads(path.read_text()), str(path)).setting
    return name, dict(p.sweep)[name]


def train_dir(out: Path, p: StudyPreset, method: str) -> Path:
    """A method's run dir; the sweep method's is the winning select run (same data, steps, seed, overrides)."""
    if method == SWEEP_METHOD:
        return out / "select" / "train" / chosen_setting(out, p)[0]
    return out / "train" / method


def _train_cmd(p: StudyPreset, method: str, run_dir: Path, data_root: Path, overrides: tuple[str, ...]) -> list[str]:
    head = [PY, str(SCRIPTS / "train.py")] if p.train_nproc == 1 else \
        [PY, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={p.train_nproc}",
         str(SCRIPTS / "train.py")]
    resume = ["--resume", "true"] if (run_dir / "checkpoints" / "latest").exists() else ["--overwrite", "true"]
    return [*head, "--config_path", str(CONFIGS / f"{method}.yaml"), "--data_root", str(data_root),
            "--run_dir", str(run_dir), "--max_steps", str(p.max_steps), "--global_batch_size",
            str(p.global_batch_size), "--per_device_batch_size", str(p.per_device_batch_size),
            "--save_interval", str(p.save_interval), "--log_interval", str(max(1, p.max_steps // 30)),
            "--data.num_workers", str(p.loader_workers), "--dev_shards", str(data_root.parent / "dev_shards"),
            "--dev_interval", str(max(1, p.max_steps // p.dev_passes)), "--dev_examples", str(p.dev_examples),
            *p.train_extra, *p.train_extra_of(method), *overrides, *resume]


def train_all(stage: str, out: Path, p: StudyPreset, runs: list[tuple[str, str, Path, tuple[str, ...]]]) -> dict:
    """Train ``(name, method, run_dir, overrides)`` runs not yet marked done; each run's summary by name."""
    todo = [(name, _train_cmd(p, method, run_dir, out / "data" / "shards", overrides))
            for name, method, run_dir, overrides in runs if not (run_dir / ".done").exists()]
    by_name = {name: run_dir for name, _, run_dir, _ in runs}

    def mark(name: str, summary: dict) -> None:
        (by_name[name] / ".done").write_text(json.dumps({"summary": summary}))
    if todo:
        run_commands(stage, out, todo, p.parallel, on_done=mark)
    results = {name: TrainRun.of(run_dir).to_json() for name, _, run_dir, _ in runs}
    return {"commands": [c for _, c in todo], "runs": results}


def stage_select(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    """Sweep ``p.sweep`` on the sweep method; pick the best by dev step AP (threshold-free) on held-out banks.

    Two selection banks come from the dev split with their own base seeds (1 and 2; the study's dev bank is
    seed 0), drawn from the same kind of behaviour mixture as the E1 banks: the noised experts and the sweep's
    own policies (the six methods are not trained yet). Settings are ranked by the step AP of the full readout
    on bank 2 (no rule needed); one-shot F1 and F1 of a rule calibrated on bank 1 are reported beside it.
    """
    sel = out / "select"
    trained = train_all("select", out, p, [(name, SWEEP_METHOD, sel / "train" / name, args)
                                           for name, args in p.sweep])
    names = [name for name, _ in p.sweep]
    exports = [(name, [PY, str(SCRIPTS / "export.py"), "--checkpoint",
                       str(sel / "train" / name / "checkpoints" / "latest"), "--out", str(sel / "exports" / name)])
               for name in names if not (sel / "exports" / name / "model.safetensors").exists()]
    run_commands("select", out, exports, p.parallel)
    pool = [*p.bank_experts, *(f"export:{sel / 'exports' / n}" for n in names)]
    banks = [(f"bank_{k}", [PY, str(SCRIPTS / "build_bank.py"), "--out", str(sel / f"bank_{k}"), "--split", "dev",
                            "--episodes_per_task", str(p.select_bank_episodes_per_task), "--tasks", listing(p.tasks),
                            "--behaviour", listing(pool), "--workers", str(max(1, p.workers // 2)),
                            "--seed", str(k), "--horizon", str(p.bank_horizon)]) for k in (1, 2)]
    run_commands("select", out, banks, 2)   # the two banks side by side, one worker each
    e1 = [PY, str(SCRIPTS / "evaluate.py"), "--mode", "e1", "--dev_bank", str(sel / "bank_1"),
          "--test_bank", str(sel / "bank_2"), "--exports", listing(str(sel / "exports" / n) for n in names),
          "--names", listing(names), "--readouts", "[full]", "--bootstrap", str(p.bootstrap),
          "--out", str(sel / "e1"), "--recalibrate", "true", *THREADS]
    run_commands("select", out, [("e1", e1)], 1)
    results = E1Results.load(sel / "e1" / "results.json")
    scores = {n: SettingScore.of(results, n, names[0]) for n in names}
    best = max(names, key=lambda n: (scores[n].step_ap if scores[n].step_ap is not None else -1.0, -names.index(n)))
    choice = SelectionChoice(best, list(dict(p.sweep)[best]), SWEEP_METHOD,
                             "step AP of the full readout on selection bank 2 (dev split; experts + the sweep's "
                             "policies)", results.always_fire_f1,
                             results.row(MethodId(best, "full")).test.step_base_rate, scores, trained["runs"])
    atomic_write_text(sel / "choice.json", json.dumps(choice.to_json(), indent=1))
    return [*trained["commands"], *(c for _, c in exports), *(c for _, c in banks), e1], choice.to_json()


def stage_train(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    name, overrides = chosen_setting(out, p)
    trained = train_all("train", out, p, [(m, m, train_dir(out, p, m), overrides) for m in METHODS])
    return trained["commands"], {"setting": name, "overrides": list(overrides), **trained["runs"]}


def stage_exports(out: Path, p: StudyPreset, methods: tuple[str, ...] = METHODS) -> tuple[list[list[str]], dict]:
    cmds = [(m, [PY, str(SCRIPTS / "export.py"), "--checkpoint", str(train_dir(out, p, m) / "checkpoints" / "latest"),
                 "--out", str(out / "exports" / m)]) for m in methods]
    res = run_commands("exports", out, cmds, p.parallel)
    return [c for _, c in cmds], {m: {"step": r.get("step"), "num_parameters": r.get("num_parameters")}
                                  for m, r in res.items()}


def behaviours(out: Path, p: StudyPreset, methods: tuple[str, ...] = METHODS) -> list[str]:
    return [*p.bank_experts, *[f"export:{out / 'exports' / m}" for m in methods]]


def stage_banks(out: Path, p: StudyPreset, methods: tuple[str, ...] = METHODS) -> tuple[list[list[str]], dict]:
    workers = max(1, p.workers // 2) if p.parallel > 1 else p.workers
    cmds = [(split, [PY, str(SCRIPTS / "build_bank.py"), "--out", str(out / "banks" / split), "--split", split,
                     "--episodes_per_task", str(p.bank_episodes_per_task), "--tasks", listing(p.tasks),
                     "--behaviour", listing(behaviours(out, p, methods)), "--workers", str(workers), "--seed", "0",
                     "--horizon", str(p.bank_horizon)]) for split in ("dev", "test")]
    res = run_commands("banks", out, cmds, min(2, p.parallel))
    groups = sorted({t.split(":")[0] for t in p.tasks})
    # in split order, not in the order the two parallel builds happened to finish (the report's row order)
    summary = {split: BankSplit(res[split]["episodes"], {g: GroupEventRate.from_json(res[split]["event_rates"][g],
                                                                                       f"build_bank {split}: {g}")
                                                         for g in groups if g in res[split]["event_rates"]}).to_json()
               for split, _ in cmds}
    return [c for _, c in cmds], summary


def stage_e1(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    cmd = [PY, str(SCRIPTS / "evaluate.py"), "--mode", "e1", "--dev_bank", str(out / "banks" / "dev"),
           "--test_bank", str(out / "banks" / "test"),
           "--exports", listing(str(out / "exports" / m) for m in METHODS), "--names", listing(METHODS),
           "--readouts", listing(BPT_READOUTS), "--bootstrap", str(p.bootstrap), "--out", str(out / "e1"),
           "--recalibrate", "true", *THREADS]
    res = run_commands("e1", out, [("e1", cmd)], 1)["e1"]
    return [cmd], {"table": str(out / "e1" / "table.md"), "f1": res.get("methods"), "speed": res.get("speed")}


def stage_e1_position0(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    """E1 of the BPT methods from chunk position 0 only (held over each stride-4 chunk): what the boundary
    readout gets from frames and instruction alone, apart from copying the phase forward within a chunk."""
    cmd = [PY, str(SCRIPTS / "evaluate.py"), "--mode", "e1", "--dev_bank", str(out / "banks" / "dev"),
           "--test_bank", str(out / "banks" / "test"),
           "--exports", listing(str(out / "exports" / m) for m in BPT_METHODS), "--names", listing(BPT_METHODS),
           "--readouts", "[full]", "--first_position", "true", "--bootstrap", str(p.bootstrap),
           "--out", str(out / "e1_position0"), "--recalibrate", "true", *THREADS]
    res = run_commands("e1_position0", out, [("e1_position0", cmd)], 1)["e1_position0"]
    return [cmd], {"results": str(out / "e1_position0" / "results.json"), "f1": res.get("methods")}


def write_control_scores(src: Path, dst: Path, seed: int) -> dict:
    """``src`` score lines plus ``control/constant`` and ``<method>/shuffled`` (scores permuted across episodes)."""
    records = read_scores(src)
    by_method = group_by_method(records)
    out = list(records)
    first = next(iter(by_method.values()))
    out += [replace(r, method=CONSTANT_CONTROL, scores=np.ones(len(r.scores))) for r in first]
    rng = random.Random(seed)
    for method, recs in by_method.items():
        order = list(range(len(recs)))
        rng.shuffle(order)
        for r, j in zip(recs, order):
            out.append(replace(r, method=MethodId.parse(method).shuffled(),
                               scores=_fit_length(recs[j].scores, len(r.scores))))
    write_scores(dst, out)
    return {"methods": len(by_method), "controls": len(by_method) + 1}


def _fit_length(donor: np.ndarray, n: int) -> np.ndarray:
    """A donor episode's scores cut, or padded with its last score, to ``n`` steps (episodes differ in length)."""
    return donor[:n] if len(donor) >= n else np.concatenate([donor, np.full(n - len(donor), donor[-1])])


def run_e1_controls(stage: str, out: Path, p: StudyPreset) -> tuple[list[str], dict]:
    """``out/e1``'s score files plus the controls (``write_control_scores``), evaluated into ``e1_controls/eval``."""
    ctrl = out / "e1_controls"
    info = {split: write_control_scores(out / "e1" / f"scores_{split}.jsonl", ctrl / f"scores_{split}.jsonl",
                                        seed=1 if split == "dev" else 2) for split in ("dev", "test")}
    cmd = [PY, str(SCRIPTS / "evaluate.py"), "--mode", "e1", "--dev_scores", str(ctrl / "scores_dev.jsonl"),
           "--test_scores", str(ctrl / "scores_test.jsonl"), "--bootstrap", str(p.bootstrap),
           "--out", str(ctrl / "eval"), "--recalibrate", "true", *THREADS]
    run_commands(stage, out, [("e1_controls", cmd)], 1)
    return cmd, {"results": str(ctrl / "eval" / "results.json"), "score_files": info}


def stage_e1_controls(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    cmd, summary = run_e1_controls("e1_controls", out, p)
    return [cmd], summary


def e2_command(out: Path, p: StudyPreset, folder: str, methods: tuple[str, ...], tasks: list[str], episodes: int,
               switching: str, extra: tuple[str, ...] = (), exports: list[Path] | None = None,
               calibration: Path | None = None) -> list[str]:
    """``evaluate.py --mode e2`` of ``methods`` (exports: ``out/exports/<method>`` unless given); a CD run switches
    by ``calibration`` (default: the study's ``e1/calibration.json``)."""
    exports = exports or [out / "exports" / m for m in methods]
    rule = ["--calibration", str(calibration or out / "e1" / "calibration.json")] if "cd" in switching else []
    return [PY, str(SCRIPTS / "evaluate.py"), "--mode", "e2",
            "--exports", listing(str(e) for e in exports), "--names", listing(methods),
            *rule, "--switching", switching,
            "--tasks", listing(tasks), "--episodes_per_task", str(episodes), "--videos_per_task", "0",
            "--bootstrap", str(p.bootstrap), "--horizon", str(p.e2_horizon), "--out", str(out / folder),
            "--greedy_actions", str(p.e2_greedy_actions).lower(), *extra, *THREADS]


def stage_e2(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    """Learned control on composites: When (FS / CD) x How (CaB-When = OFF, CaB = ON), the paper's Table 2."""
    cmd = e2_command(out, p, "e2", BPT_METHODS, list(p.e2_composites), p.e2_episodes_per_task, "[fs, cd]")
    res = run_commands("e2", out, [("e2", cmd)], 1)["e2"]
    return [cmd], {"table": str(out / "e2" / "table.md"), "episodes": res.get("episodes"), "speed": res.get("speed")}


def stage_e2_single(out: Path, p: StudyPreset, methods: tuple[str, ...] = METHODS) -> tuple[list[list[str]], dict]:
    """Learned control, Single-SR of ``methods`` over the single tasks (all 32 unless the preset names some)."""
    from prismatic_cab.data.tasks import TASKS  # the registry only (no torch)

    singles = list(p.e2_single_tasks) or sorted(t for t, task in TASKS.items() if task.single)
    cmd = e2_command(out, p, "e2_single", methods, singles, p.e2_single_episodes_per_task, "[fs]",
                     ("--batch_size", "32"))   # one policy call steps 32 episodes: the tiny model's cost is per call
    res = run_commands("e2_single", out, [("e2_single", cmd)], 1)["e2_single"]
    return [cmd], SingleSRSummary(len(singles), res.get("episodes"), res.get("speed")).to_json()


def stage_e2_scripted(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    """Scripted control (beyond the paper): the expert acts, each method's calibrated wrapper switches."""
    cmd = e2_command(out, p, "e2_scripted", METHODS, list(p.e2_composites), p.e2_episodes_per_task, "[fs, cd]",
                     ("--control", "scripted", "--expert_noise", str(p.scripted_noise)))
    res = run_commands("e2_scripted", out, [("e2_scripted", cmd)], 1)["e2_scripted"]
    return [cmd], {"episodes": res.get("episodes"), "speed": res.get("speed")}


AUDIT_CASES = ("success", "false_trigger", "late_trigger")


def pick_audit_episodes(scores_path: Path, calibration_path: Path, method: str) -> dict[str, str | None]:
    """One test episode per audit case for ``method``'s frozen rule (first in bank order; None if none).

    success: the first Complete(t) lands within Delta of t*; false trigger: it fires in a no-event
    episode or before t* - Delta; late trigger: it fires after t* + Delta (else: an event it misses).
    """
    from prismatic_cab.eval.core.calibration_file import CalibrationFile
    from prismatic_cab.eval.core.scores_io import read_scores
    from prismatic_cab.eval.core.switching import first_trigger

    calib = CalibrationFile.load(calibration_path)
    rule, delta = calib.entry(method).rule, calib.delta
    picked: dict[str, str | None] = {case: None for case in AUDIT_CASES}
    missed = None
    for rec in read_scores(scores_path):
        if rec.method != method:
            continue
        t = first_trigger(rec.scores, rule)
        if rec.t_star is None:
            case = "false_trigger" if t is not None else None
        elif t is None:
            case, missed = None, missed or rec.episode
        else:
            case = "success" if abs(t - rec.t_star) <= delta else \
                "false_trigger" if t < rec.t_star - delta else "late_trigger"
        if case is not None and picked[case] is None:
            picked[case] = rec.episode
    if picked["late_trigger"] is None:
        picked["late_trigger"] = missed   # no late trigger at all: show an event the rule misses
    return picked


def stage_audit(out: Path, p: StudyPreset) -> tuple[list[list[str]], dict]:
    picked = pick_audit_episodes(out / "e1" / "scores_test.jsonl", out / "e1" / "calibration.json", "cab/full")
    chosen = [e for e in picked.values() if e is not None]
    cmd = [PY, str(SCRIPTS / "evaluate.py"), "--mode", "audit", "--export", str(out / "exports" / "cab"),
           "--names", "[cab]", "--bank", str(out / "banks" / "test"),
           "--calibration", str(out / "e1" / "calibration.json"), "--out", str(out / "audit"), *THREADS]
    if chosen:
        cmd += ["--episodes", listing(dict.fromkeys(chosen))]
    res = run_commands("audit", out, [("audit", cmd)], 1)["audit"]
    summary = AuditSummary(res.get("plots"), picked, str(out / "audit" / "reliability.png"), res.get("ece"))
    return [cmd], summary.to_json()


