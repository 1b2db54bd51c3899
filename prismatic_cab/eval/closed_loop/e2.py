"""E2: closed-loop evaluation of exports with switching enabled, resumable, with videos.

For every export and switching mode (``fs`` fixed schedule, ``cd`` the calibrated CaB-When
wrapper; ``rollout`` defines both), single tasks run to T_max 600 and composites to 1800. Episode
i of a task gets the seed ``episode_seed("e2", seed, i)`` (the test side, apart from the bank's
seeds). Each finished episode is appended as one line to ``episodes.jsonl`` (written and flushed
at once), so a killed evaluation resumes without redoing finished episodes; a torn last line of a
killed run is dropped on resume. The first ``videos_per_task`` episodes of each task (per export and
mode) are kept as VPT recordings under ``videos/``. ``results.json`` and ``table.md`` are
recomputed from ``episodes.jsonl`` at the end. An episode ends at its horizon or as soon as every
sub-task has succeeded (nothing later changes its outcome).

Timing (Premature / Overrun / Hit) is judged against the paper's *offline* completion time t*:
for each export and composite episode seed, a reference rollout with switching OFF (same seed,
same control, no video) runs until sub-task 1 first succeeds or the horizon; its step is the
episode's ``t_star`` (null: never). References are appended to ``reference.jsonl`` and resume
the same way; they are run once per export and shared by its switching modes.

``control="scripted"`` (beyond the paper; isolates *when*): the testbed's scripted expert (noise
``expert_noise``) acts and follows the active sub-instruction; the export only supplies the
completion scores that the CD wrapper switches by. A folder holds one control: records of the
other are refused on resume.

**A folder is keyed by everything that changes a result.** An episode's key
(``name|mode|tasks|i``) says which episode it is; its ``settings`` say what produced it:
``SETTINGS`` = the export's weights and config (sha256 from its manifest), the calibration
file's sha256 and the readout (CD episodes only: FS episodes and the references read no rule,
so they store null), the horizon actually run (``--horizon`` or the paper's T_max), ``--seed``,
``--greedy``, ``--greedy_actions``, ``--stride``, ``--batch_size`` (episodes of one group share a sampling generator),
the control, the expert noise (scripted control only, else null) and the environment. Why: a rerun
with ``--horizon 40`` into a folder of 60-step episodes stepped nothing and reported the old
episodes as the new result. Every record already in the folder must have been produced with this
run's settings (those of its export, when this run evaluates that export, and the CD-only ones when
this run has CD): then finished episodes are resumed and new tasks, exports or modes are added;
otherwise the run is refused before anything is written, naming the file, line and first differing
setting, and ``overwrite=True`` (``--overwrite true``) starts afresh: the E2 files there
(``E2_ARTIFACTS``) are moved aside and deleted once the new run has succeeded (moved back if it is
refused or fails; ``util.replace_on_success``). A line that is not a record (no ``key``, no ``settings``: written before
settings were recorded) or a key listed twice (two writers) is refused the same way.

The folder is held (``util/folder_lock.hold_output_folder``) while it is written: a second E2 run
into it is refused naming the holder's host and pid. A full disk while appending a record is one
line naming the folder and its free space; recordings of unfinished episodes are dropped (no
``.tmp`` left) and a rerun resumes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from prismatic_cab.data.tasks import COMPOSITES, TASKS
from prismatic_cab.eval.closed_loop.e2_types import (  # noqa: F401  (RECORD_FIELDS: re-exported)
    RECORD_FIELDS,
    E2Record,
    EpisodeKey,
    record_from_json,
    record_to_json,
)
from prismatic_cab.eval.closed_loop.envs import TestbedEnv, horizon_for
from prismatic_cab.eval.closed_loop.rollout import EpisodeSpec, drop_unpublished_recordings, run_episodes
from prismatic_cab.eval.core.calibration_file import CalibrationFile
from prismatic_cab.eval.core.learnable_readout import LearnableReadout
from prismatic_cab.eval.exported.policy import EvalPolicy
from prismatic_cab.sim.seeds import episode_seed
from prismatic_cab.util.folder_lock import hold_output_folder
from prismatic_cab.util.io import append_text, read_json_lines
from prismatic_cab.util.replace_on_success import replaced_on_success

EPISODES_FILE = "episodes.jsonl"
REFERENCE_FILE = "reference.jsonl"
ENVIRONMENTS = ("testbed", "minestudio")
CONTROLS = ("learned", "scripted")
#: what produced a record (its ``settings``), in the order a refusal names the first difference
SETTINGS = ("export_sha256", "export_config_sha256", "calibration_sha256", "readout", "horizon", "seed", "greedy",
            "greedy_actions", "stride", "batch_size", "control", "expert_noise", "env")
EXPORT_SETTINGS = ("export_sha256", "export_config_sha256")   # compared when this run evaluates the record's export
CD_SETTINGS = ("calibration_sha256", "readout")                # read by CD episodes only (null in the others)
#: what an E2 run writes into its folder, and so what ``--overwrite true`` deletes (nothing else is touched)
E2_ARTIFACTS = (EPISODES_FILE, REFERENCE_FILE, "results.json", "table.md", "speed.json", "videos")
OVERWRITTEN = ".e2_overwritten"   # where --overwrite true keeps the old E2 files until the new run has succeeded


@dataclass(frozen=True)
class ExportIdentity:
    """An export as its records name it, read from its manifest before any policy is loaded."""

    path: str
    name: str
    weights_sha256: str
    config_sha256: str

    @classmethod
    def read(cls, export: str, name: str | None) -> ExportIdentity:
        manifest = Path(export) / "manifest.json"
        if not manifest.is_file():
            raise ValueError(f"exports: {export} is not an export folder (no manifest.json; write one with "
                             "vla_scripts/export.py)")
        try:
            data = json.loads(manifest.read_text())
        except json.JSONDecodeError as err:
            raise ValueError(f"{manifest}: not valid JSON ({err})") from None
        missing = [k for k in ("sha256", "config_sha256") if not isinstance(data, dict) or k not in data]
        if missing:
            raise ValueError(f"{manifest}: missing field(s) {missing} (re-export with vla_scripts/export.py)")
        return cls(str(export), name or Path(export).resolve().name, data["sha256"], data["config_sha256"])


def resolve_task_sets(tasks: str | list) -> list[tuple[str, ...]]:
    """``single`` | ``composite`` | a list of task ids and ``A+B`` composites -> task tuples."""
    if tasks == "single":
        return [(t,) for t, task in sorted(TASKS.items()) if task.single]
    if tasks == "composite":
        return [tuple(pair) for pair in COMPOSITES]
    if isinstance(tasks, str):
        tasks = [tasks]
    out = []
    for entry in tasks:
        parts = tuple(str(entry).split("+"))
        for p in parts:
            if p not in TASKS:
                raise ValueError(f"tasks: unknown task {p!r} in {entry!r}; expected ids like 'mine:oak_log' "
                                 "or composites like 'mine:oak_log+craft:crafting_table'")
        if len(parts) > 1 and parts not in {tuple(c) for c in COMPOSITES}:
            known = ["+".join(c) for c in COMPOSITES]
            raise ValueError(f"tasks: {entry!r} is not one of the registry's composites {known}")
        out.append(parts)
    return out


def plan_episodes(name: str, switching: str, task_sets: list[tuple[str, ...]], episodes_per_task: int,
                  seed: int) -> list[EpisodeSpec]:
    return [EpisodeSpec(str(EpisodeKey(name, switching, ts, i)), ts, episode_seed("e2", seed, i))
            for ts in task_sets for i in range(episodes_per_task)]


def read_finished(path: Path) -> list[E2Record]:
    """Finished episode records; a torn last line (a run killed mid-write) is dropped and cut off the file
    (``util.io.read_json_lines``). A line that is not a record with every ``RECORD_FIELDS`` field, or a key
    listed twice (two writers appended), is refused naming ``file:line``."""
    if not path.is_file():
        return []
    records, lines = [], {}
    for line in read_json_lines(path, resumable=True):
        n = line.number
        try:
            record = record_from_json(line.value, f"{path}:{n}")
        except ValueError as err:
            raise ValueError(f"{err}; use --overwrite true to start {path.parent} afresh, or another --out") from None
        if record["key"] in lines:
            raise ValueError(f"{path}:{n}: episode {record['key']!r} is already on line {lines[record['key']]} "
                             f"(two runs appended to this folder); use --overwrite true to start {path.parent} "
                             "afresh, or another --out")
        lines[record["key"]] = n
        records.append(record)
    return records


def _check_run_args(env: str, control: str, exports: list[str], names: list[str] | None) -> None:
    if env not in ENVIRONMENTS:
        raise ValueError(f"env: expected one of {list(ENVIRONMENTS)}, got {env!r}")
    if control not in CONTROLS or (control == "scripted" and env != "testbed"):
        raise ValueError(f"control: expected one of {list(CONTROLS)} ('scripted' on the testbed only), "
                         f"got {control!r} with env {env!r}")
    if names and len(names) != len(exports):
        raise ValueError(f"names: {len(names)} names for {len(exports)} exports")


def _read_identities(exports: list[str], names: list[str] | None) -> list[ExportIdentity]:
    """Every export's identity from its manifest; two exports of one name are refused (their keys would clash)."""
    identities = [ExportIdentity.read(e, names[i] if names else None) for i, e in enumerate(exports)]
    taken = {}
    for ident in identities:
        if ident.name in taken:
            raise ValueError(f"exports: {taken[ident.name]} and {ident.path} are both named {ident.name!r} (their "
                             "episodes would share keys); give --names")
        taken[ident.name] = ident.path
    return identities


def run_e2(exports: list[str], out: str | Path, *, calibration: str | None, switching: list[str],
           tasks: str | list = "single", episodes_per_task: int = 10, names: list[str] | None = None,
           readout: str = "full", stride: int = 4, greedy: bool = False, greedy_actions: bool = False,
           seed: int = 0, batch_size: int = 8,
           videos_per_task: int = 2, horizon: int | None = None, env: str = "testbed",
           control: str = "learned", expert_noise: float = 0.0, overwrite: bool = False,
           progress: bool | None = None) -> tuple[list[dict], dict]:
    """Run (or resume) every (export, switching) pair; returns all episode records and the measured speeds.

    ``horizon`` shortens T_max (600 single / 1800 composite) for smoke runs only. ``env`` is
    ``testbed`` (videos are recorded) or ``minestudio`` (the real game; see ``minestudio_env``).
    ``overwrite`` replaces the folder's E2 files (``E2_ARTIFACTS``); they are kept until this run succeeds.
    """
    _check_run_args(env, control, exports, names)
    out = Path(out)
    progress = sys.stderr.isatty() if progress is None else progress
    task_sets = resolve_task_sets(tasks)
    calib = CalibrationFile.load(calibration) if calibration else None
    if "cd" in switching and calib is None:
        raise ValueError("switching 'cd' needs --calibration (the calibration.json written by --mode e1)")
    identities = _read_identities(exports, names)
    run = _RunSettings(calibration_sha256=hashlib.sha256(Path(calibration).read_bytes()).hexdigest()
                       if calibration else None, readout=readout, horizon=horizon, seed=seed, greedy=greedy,
                       greedy_actions=greedy_actions, stride=stride, batch_size=batch_size, control=control,
                       expert_noise=expert_noise, env=env,
                       switching=tuple(switching), exports={i.name: i for i in identities})
    job = _E2Job(out, run, calib, calibration, task_sets, episodes_per_task, videos_per_task, progress)
    out.mkdir(parents=True, exist_ok=True)
    with hold_output_folder(out), replaced_on_success(out, E2_ARTIFACTS, OVERWRITTEN, overwrite):
        job.resume()
        return job.run(exports, identities)


@dataclass(frozen=True)
class _RunSettings:
    """This run's settings, and the ``settings`` of each record it writes (``SETTINGS``)."""

    calibration_sha256: str | None
    readout: str
    horizon: int | None
    seed: int
    greedy: bool
    greedy_actions: bool
    stride: int
    batch_size: int
    control: str
    expert_noise: float
    env: str
    switching: tuple[str, ...]
    exports: dict

    def of(self, export: ExportIdentity, mode: str, tasks: tuple[str, ...]) -> dict:
        cd = mode == "cd"
        return {"export_sha256": export.weights_sha256, "export_config_sha256": export.config_sha256,
                "calibration_sha256": self.calibration_sha256 if cd else None, "readout": self.readout if cd else None,
                "horizon": self.horizon or horizon_for(tasks), "seed": self.seed, "greedy": self.greedy,
                "greedy_actions": self.greedy_actions, "stride": self.stride, "batch_size": self.batch_size,
                "control": self.control,
                "expert_noise": self.expert_noise if self.control == "scripted" else None, "env": self.env}

    def check(self, record: dict, file: Path, line: int, out: Path) -> None:
        """Refuse ``record`` (line ``line`` of ``file``) unless this run would have produced it the same way."""
        held = record["settings"]
        missing = [k for k in SETTINGS if not isinstance(held, dict) or k not in held]
        if missing:
            raise ValueError(f"{file}:{line}: the record's settings have no {missing[0]!r} (written before E2 "
                             f"recorded every setting); use --overwrite true to start {out} afresh, or another --out")
        export = self.exports.get(record["export"])
        want = self.of(export if export is not None else ExportIdentity("", "", "", ""), record["switching"],
                       tuple(record["tasks"]))
        for field in SETTINGS:
            if (field in EXPORT_SETTINGS and export is None) or (field in CD_SETTINGS and "cd" not in self.switching):
                continue   # another export's identity, or a rule this run does not switch by
            if held[field] == want[field]:
                continue
            again = f"use another --out (or --overwrite true to start {out} afresh)"
            if field == "control":
                raise ValueError(f"{file}: holds episodes under {held[field]} control, this run is {want[field]}; "
                                 f"{again}")
            if field == "export_sha256":
                raise ValueError(f"{file}: episodes of {record['export']!r} were run with other weights than "
                                 f"{export.path} (sha256 {want[field][:12]}...); {again}")
            raise ValueError(f"{file}:{line}: episode {record['key']!r} was run with {field} {held[field]!r}, this "
                             f"run has {want[field]!r}; rerun with the same settings to resume, --overwrite true "
                             f"to start {out} afresh, or another --out")


def _switch_rule(policy, export, calib, readout: str):
    """The frozen CD rule of ``policy``'s method (one clear line if the file has none or it is another export's)."""
    method = policy.method_names((readout,))[0]
    try:   # weights: a rule calibrated on other weights is refused
        return calib.rule_for(method, policy.head, policy.bpt_window, readout if policy.is_bpt else None,
                              weights=(policy.weights_sha256, export))
    except KeyError as err:  # no rule for this method: one clear line (exit code 2), not a traceback
        raise ValueError(err.args[0]) from None


def _check_rules(exports, identities, calib, readout: str) -> None:
    """Every export's CD rule before any episode runs, so a refusal leaves the folder as it was (each export is
    loaded once more for it; the policies are not kept)."""
    for export, ident in zip(exports, identities):
        _switch_rule(EvalPolicy.load(export, ident.name), export, calib, readout)


@dataclass
class _E2Job:
    """One E2 run inside its held folder: the records already there, and the steps that add the missing ones."""

    out: Path
    settings: _RunSettings
    calib: CalibrationFile | None
    calibration: str | None
    task_sets: list[tuple[str, ...]]
    episodes_per_task: int
    videos_per_task: int
    progress: bool
    finished: list[E2Record] = dataclasses.field(default_factory=list)
    references: list[E2Record] = dataclasses.field(default_factory=list)
    done: set[str] = dataclasses.field(default_factory=set)
    requested: set[str] = dataclasses.field(default_factory=set)
    stats: dict = dataclasses.field(default_factory=dict)

    @property
    def path(self) -> Path:
        return self.out / EPISODES_FILE

    @property
    def ref_path(self) -> Path:
        return self.out / REFERENCE_FILE

    def resume(self) -> None:
        """Read the folder's records; each must match this run's settings (else refused naming file:line)."""
        self.finished, self.references = read_finished(self.path), read_finished(self.ref_path)
        for file, recs in ((self.path, self.finished), (self.ref_path, self.references)):
            for n, record in enumerate(recs, 1):
                self.settings.check(record, file, n, self.out)
        self.done = {r["key"] for r in self.finished + self.references}

    def run(self, exports: list[str], identities: list[ExportIdentity]) -> tuple[list[dict], dict]:
        """Every (export, mode) pair's missing episodes, then each export's references; the records of this run."""
        switches = self.calib is not None and "cd" in self.settings.switching
        if switches:
            _check_rules(exports, identities, self.calib, self.settings.readout)
        for export, ident in zip(exports, identities):
            policy = _load_policy(export, ident)
            rule = _switch_rule(policy, export, self.calib, self.settings.readout) if switches else None
            learnable = self._learnable(policy, rule)
            for mode in self.settings.switching:
                self.run_mode(policy, ident, mode, rule if mode == "cd" else None, learnable)
            self.run_references(policy, ident)
        # the folder may also hold episodes of other exports, modes or task sets from earlier runs: report this one's
        return with_offline_t_star([r for r in self.finished if r["key"] in self.requested],
                                   [r for r in self.references if r["key"] in self.requested]), self.stats

    def _learnable(self, policy: EvalPolicy, rule) -> LearnableReadout | None:
        """The learnable readout a ``learnable`` rule reads (saved beside the rule in calibration.json)."""
        if rule is None or rule.kernel != "learnable":
            return None
        method = policy.method_names((self.settings.readout,))[0]
        return LearnableReadout.from_json(self.calib.entry(method).learnable, f"{self.calibration}: methods.{method}")

    def _plan(self, policy: EvalPolicy, mode: str, task_sets: list[tuple[str, ...]]) -> list[EpisodeSpec]:
        """This run's episodes of (policy, mode); those not yet finished are the ones to run."""
        specs = plan_episodes(policy.name, mode, task_sets, self.episodes_per_task, self.settings.seed)
        self.requested |= {s.key for s in specs}
        return [s for s in specs if s.key not in self.done]

    def run_mode(self, policy: EvalPolicy, ident: ExportIdentity, mode: str, rule, learnable) -> None:
        """The missing episodes of one (export, switching mode), the first ``videos_per_task`` of a task recorded."""
        todo = self._plan(policy, mode, self.task_sets)
        recording = {}   # key -> env of an episode whose video is not published yet
        on_done = partial(self._finish, policy=policy, ident=ident, mode=mode, recording=recording)
        run = self.settings
        try:
            _, speed = run_episodes(policy, todo, partial(self._episode_env, recording=recording), switching=mode,
                                    rule=rule, stride=run.stride, greedy=run.greedy,
                                    greedy_actions=run.greedy_actions, seed=run.seed,
                                    batch_size=run.batch_size, learnable=learnable, on_done=on_done,
                                    make_actor=self._actor_maker(), stop_on_success=True, progress=self.progress)
        except BaseException:
            drop_unpublished_recordings(recording.values())  # no half video (nor its .tmp) stays behind
            raise
        self.stats[f"{policy.name}|{mode}"] = speed

    def run_references(self, policy: EvalPolicy, ident: ExportIdentity) -> None:
        """The offline t* of each composite seed: switching OFF until sub-task 1 first succeeds."""
        composites = [ts for ts in self.task_sets if len(ts) > 1]
        if not composites:
            return
        todo, run = self._plan(policy, "reference", composites), self.settings
        _, speed = run_episodes(policy, todo, self._bare_env, switching="off", stride=run.stride,
                                greedy=run.greedy, greedy_actions=run.greedy_actions, seed=run.seed,
                                batch_size=run.batch_size,
                                on_done=partial(self._finish_reference, policy=policy, ident=ident),
                                make_actor=self._actor_maker(), stop_on_first_success=True, progress=self.progress)
        self.stats[f"{policy.name}|reference"] = speed

    def _actor_maker(self):
        """Scripted control: the expert acts (``make_actor(spec, env)``); learned control: None (the policy acts)."""
        run = self.settings
        return partial(_scripted_actor, noise=run.expert_noise) if run.control == "scripted" else None

    def _bare_env(self, spec: EpisodeSpec):
        return _bare_env(self.settings.env, spec, self.settings.horizon)

    def _episode_env(self, spec: EpisodeSpec, *, recording: dict):
        """An episode's env; the first ``videos_per_task`` of each task record a video (testbed only)."""
        made = self._bare_env(spec)
        key = EpisodeKey.parse(spec.key)
        if self.settings.env == "testbed" and key.index < self.videos_per_task:
            made.record_to(self.out / "videos", key.video_name())
            recording[spec.key] = made
        return made

    def _finish(self, result, env, *, policy: EvalPolicy, ident: ExportIdentity, mode: str, recording: dict) -> None:
        """A finished episode: its video published (env closed) and its record appended at once."""
        env.close()
        recording.pop(result.spec.key, None)
        run = self.settings
        record = _record(result, policy, mode, run.control, run.of(ident, mode, result.spec.tasks))
        append_text(self.path, record_to_json(record))
        self.finished.append(record)

    def _finish_reference(self, result, env, *, policy: EvalPolicy, ident: ExportIdentity) -> None:
        env.close()
        run = self.settings
        record = _record(result, policy, "off", run.control, run.of(ident, "off", result.spec.tasks))
        append_text(self.ref_path, record_to_json(record))
        self.references.append(record)


def _scripted_actor(spec: EpisodeSpec, env, *, noise: float):
    """The testbed's scripted expert for one episode (``control="scripted"``)."""
    from prismatic_cab.sim.experts import make_expert

    return make_expert(env.env, seed=spec.seed, noise=noise)


def _load_policy(export: str, ident: ExportIdentity) -> EvalPolicy:
    """The export's policy; refused if its weights changed since this run read the manifest."""
    policy = EvalPolicy.load(export, ident.name)
    if policy.weights_sha256 != ident.weights_sha256:
        raise ValueError(f"{export}/manifest.json changed while this run started (sha256 "
                         f"{ident.weights_sha256[:12]}... then {policy.weights_sha256[:12]}...)")
    return policy


def _record(result, policy: EvalPolicy, mode: str, control: str, settings: dict) -> E2Record:
    """One line of ``episodes.jsonl``/``reference.jsonl``; ``seed`` is the episode's, ``settings["seed"]`` the run's."""
    return E2Record(key=result.spec.key, export=policy.name, export_sha256=policy.weights_sha256,
                    switching=mode, how_on=policy.how_on, control=control,
                    tasks=list(result.spec.tasks), seed=result.spec.seed,
                    first_success=result.first_success, switch_step=result.switch_step,
                    success=result.success, length=result.length, settings=settings)


def _bare_env(env: str, spec: EpisodeSpec, horizon: int | None):
    if env == "minestudio":
        from prismatic_cab.eval.closed_loop.minestudio_env import MineStudioEnv

        return MineStudioEnv(spec.tasks, max_steps=horizon)
    return TestbedEnv(spec.tasks, max_steps=horizon)


def with_offline_t_star(records: list[dict], references: list[dict]) -> list[dict]:
    """Copies of ``records``, each composite given ``t_star`` = its reference's first success of sub-task 1
    (same export, task tuple and seed); a composite without a reference is an error, not untimed."""
    t_star = {(r["export"], tuple(r["tasks"]), r["seed"]): r["first_success"][0] for r in references}
    out = []
    for r in records:
        r = dict(r)
        if len(r["tasks"]) > 1:
            key = (r["export"], tuple(r["tasks"]), r["seed"])
            if key not in t_star:
                raise ValueError(f"episode {r['key']}: no switching-OFF reference for {key} in {REFERENCE_FILE}")
            r["t_star"] = t_star[key]
        out.append(r)
    return out
