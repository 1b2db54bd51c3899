"""``evaluate.py``'s config: one dataclass for the three modes (e1, e2, audit), validated before anything runs."""

from __future__ import annotations

from dataclasses import dataclass, field

import yaml

from prismatic_cab.conf.validation import require, require_choice
from prismatic_cab.eval.core.calibration import CRITERIA, DEFAULT_L_GRID
from prismatic_cab.eval.core.switching import BPT_READOUTS

MODES = ("e1", "e2", "audit")


@dataclass
class EvaluateConfig:
    mode: str = "e1"                      # e1 | e2 | audit
    out: str = ""                         # results folder
    seed: int = 0                         # bootstrap, BPT/action sampling and E2 episode seeds
    # --- E1 ----------------------------------------------------------------------------------------
    dev_scores: str = ""                  # scores.jsonl of the dev bank (any detector) ...
    test_scores: str = ""                 # ... and of the test bank
    dev_bank: str = ""                    # or: banks + exports, scored here first
    test_bank: str = ""                  # ... and the test bank
    calibration: str = ""                 # e1: evaluate test with this frozen file; e2: the rules to switch by
    recalibrate: bool = False             # e1: replace an existing out/calibration.json
    calibrate_by: str = "f1"              # e1: dev metric the rule is chosen by: f1 (the paper's) | oneshot_f1
    bootstrap: int = 2000                 # hierarchical-bootstrap replicates
    L_grid: list[int] = field(default_factory=lambda: list(DEFAULT_L_GRID))  # windows L tried in calibration
    readouts: list[str] = field(default_factory=lambda: ["full"])  # BPT readouts, one method row each
    first_position: bool = False          # hold each chunk's position-0 readout over the chunk (detection at pos 0)
    # --- policies ----------------------------------------------------------------------------------
    exports: list[str] = field(default_factory=list)  # export folders of the policies evaluated
    names: list[str] = field(default_factory=list)   # method names (default: the export folder names)
    stride: int = 4                       # query every `stride` steps (the paper's inference stride)
    greedy: bool = False                  # argmax BPT tokens / actions instead of sampling
    greedy_actions: bool = False          # e2: argmax the actions only (a How-ON BPT token is still sampled)
    batch_size: int = 16                  # queries (E1) or episodes (E2) per policy call
    num_threads: int = 0                  # torch intra-op threads on CPU (0 = torch's default); tiny models: 1
    # --- E2 ----------------------------------------------------------------------------------------
    switching: list[str] = field(default_factory=lambda: ["fs", "cd"])  # fs (fixed schedule) | cd (wrapper)
    tasks: str = "single"                 # single | composite | '[mine:oak_log, mine:oak_log+craft:crafting_table]'
    episodes_per_task: int = 10          # E2 episodes per task
    readout: str = "full"                 # the BPT readout whose calibrated rule CD switches by
    videos_per_task: int = 2             # E2 episodes per task saved as video
    env: str = "testbed"                  # testbed | minestudio (the real game; needs MineStudio + Java)
    control: str = "learned"              # learned: the policy acts | scripted: the testbed expert acts, the
    expert_noise: float = 0.0             #   policy only scores (isolates *when*); the expert's noise level
    horizon: int = 0                      # 0 = the paper's T_max (600 single / 1800 composite); smoke runs only
    overwrite: bool = False               # e2: start --out afresh (its records were run with other settings)
    # --- audit -------------------------------------------------------------------------------------
    export: str = ""                     # the export to audit
    bank: str = ""                       # the bank to audit it on
    episodes: list[str] = field(default_factory=list)  # recordings to plot (default: the first few)
    heatmap: bool = False                 # full class heat map instead of stacked phase masses

    def __post_init__(self) -> None:
        require_choice(self.mode, "mode", MODES)
        require(bool(self.out), "out", "a results folder", self.out)
        require(self.bootstrap >= 0, "bootstrap", "an integer >= 0", self.bootstrap)
        require(self.stride >= 1, "stride", "an integer >= 1", self.stride)
        require(self.num_threads >= 0, "num_threads", "an integer >= 0 (0 = torch's default)", self.num_threads)
        require(self.batch_size >= 1, "batch_size", "an integer >= 1", self.batch_size)
        require(self.episodes_per_task >= 1, "episodes_per_task", "an integer >= 1", self.episodes_per_task)
        require(self.horizon >= 0, "horizon", "an integer >= 0 (0 = the paper's T_max)", self.horizon)
        require_choice(self.env, "env", ("testbed", "minestudio"))
        require_choice(self.control, "control", ("learned", "scripted"))
        require(self.control == "learned" or self.env == "testbed", "control",
                "'learned' with --env minestudio (the scripted expert drives the testbed only)", self.control)
        require(0.0 <= self.expert_noise <= 1.0, "expert_noise", "a level in [0, 1]", self.expert_noise)
        require(self.videos_per_task >= 0, "videos_per_task", "an integer >= 0", self.videos_per_task)
        for r in self.readouts:
            require_choice(r, "readouts", BPT_READOUTS)
        require_choice(self.readout, "readout", BPT_READOUTS)
        require_choice(self.calibrate_by, "calibrate_by", CRITERIA)
        for s in self.switching:
            require_choice(s, "switching", ("fs", "cd"))
        if self.mode == "e1":
            from_scores = bool(self.dev_scores or self.test_scores)
            from_banks = bool(self.dev_bank or self.test_bank or self.exports)
            require(from_scores != from_banks, "mode e1",
                    "either --dev_scores/--test_scores or --dev_bank/--test_bank/--exports", "both or neither")
            if from_scores:
                require(bool(self.test_scores), "test_scores", "a scores.jsonl file", self.test_scores)
                require(bool(self.dev_scores) != bool(self.calibration), "dev_scores/calibration",
                        "dev scores to calibrate on, or a frozen --calibration (not both)", self.calibration)
            else:
                require(bool(self.test_bank) and bool(self.exports), "test_bank/exports", "a bank and exports",
                        (self.test_bank, self.exports))
                require(bool(self.dev_bank) != bool(self.calibration), "dev_bank/calibration",
                        "a dev bank to calibrate on, or a frozen --calibration (not both)", self.calibration)
        elif self.mode == "e2":
            require(bool(self.exports), "exports", "one or more export folders", self.exports)
        else:
            require(bool(self.export) and bool(self.bank), "export/bank", "an export and a bank",
                    (self.export, self.bank))

    def task_spec(self) -> str | list:
        """``tasks`` as given: ``single``, ``composite`` or a YAML list of ids."""
        text = self.tasks.strip()
        if text.startswith("["):
            value = yaml.safe_load(text)
            require(isinstance(value, list) and bool(value), "tasks", "a non-empty list", self.tasks)
            return [str(v) for v in value]
        return text
