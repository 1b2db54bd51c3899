"""Data configs: how shards are built from recordings, and how the training loader reads them."""

from __future__ import annotations

from dataclasses import dataclass, field

from prismatic_cab.conf.validation import require, require_choice

NEGATIVE_TASKS = ("hashed", "recorded")   # crop.negative_tasks
#: How a source picture fills the model's square input (``prismatic_cab.data.preprocess``): ``full`` = the whole
#: view resized; ``fovea`` = the whole view in the top half, a finer crop around the crosshair / GUI cursor below.
FRAME_LAYOUTS = ("full", "fovea")


@dataclass
class CropConfig:
    pre_event: int = 200                 # decision steps start up to this many steps before t*
    bpt_window: int = 20                 # post-event decision range is bpt_window + post_buffer steps (match bpt.K)
    post_buffer: int = 10                # extra post-event decision steps beyond the BPT window
    context_frames: int = 4              # F: frames stored before the first decision step
    chunk_len: int = 6                   # C: actions stored after the last decision step
    # issue 18's flag (off = the paper's design): a recording with no event of any built task also yields
    # whole-recording segments labelled "no event" (d = NO_EVENT: out of window everywhere) for up to this many
    # of the built tasks (chosen per recording by a hash), so training sees episodes where the event never comes
    negatives_per_recording: int = 0
    # which tasks those segments are for: "hashed" (N of the built tasks by a hash of (recording, task)) or
    # "recorded" (the task a rollout was recorded for, from its <recording>.episode.json sidecar; N must be 1):
    # a failing rollout is a negative of its own instruction, not of one it never acted on
    negative_tasks: str = "hashed"

    def __post_init__(self) -> None:
        for name in ("pre_event", "bpt_window", "post_buffer", "context_frames", "chunk_len",
                     "negatives_per_recording"):
            value = getattr(self, name)
            require(isinstance(value, int) and value >= 0, f"crop.{name}", "an integer >= 0", value)
        require(self.context_frames >= 1 and self.chunk_len >= 1, "crop.context_frames/chunk_len", ">= 1",
                (self.context_frames, self.chunk_len))
        require_choice(self.negative_tasks, "crop.negative_tasks", NEGATIVE_TASKS)
        require(self.negative_tasks != "recorded" or self.negatives_per_recording == 1, "crop.negatives_per_recording",
                "1 with crop.negative_tasks 'recorded' (a rollout was recorded for one task)",
                self.negatives_per_recording)


@dataclass
class BuildShardsConfig:
    input: str = ""                      # folder of recordings (<name>.mp4 + <name>.jsonl, any depth)
    output: str = ""                     # shard folder (tar shards, per-shard indexes, manifest.json)
    tasks: list[str] = field(default_factory=list)  # task ids; empty = every registered task
    workers: int = 1                     # parallel processes
    strict: bool = False                 # fail on the first bad recording instead of skipping it
    recordings_per_shard: int = 8        # recordings packed into one tar shard
    frame_size: int = 224                # stored frame size (the model's input)
    jpeg_quality: int = 90               # JPEG quality of the stored frames (1..100)
    # issue 18's acting flag (off = "full", the paper's whole-view frame): "fovea" stores the whole view in the top
    # half and the crop around where the agent points in the bottom half (the same preprocessing evaluation uses)
    frame_layout: str = "full"
    fovea_source_width: int = 224        # fovea layout: source pixels across the crop (of 640; 224 = 1:1 at 224 px)
    dev_fraction: float = 0.1            # split of recordings (deterministic, by name)
    test_fraction: float = 0.1           # share of recordings in the test split
    split_seed: int = 0                  # seed of the deterministic by-name split
    stitch_sessions: bool = False        # one episode per VPT session (event baselines from its start)
    overwrite: bool = False              # delete this builder's files in `output` and rebuild (else resume/refuse)
    crop: CropConfig = field(default_factory=CropConfig)

    def __post_init__(self) -> None:
        require(bool(self.input), "input", "a folder of recordings", self.input)
        require(bool(self.output), "output", "an output folder", self.output)
        require(self.workers >= 1, "workers", "an integer >= 1", self.workers)
        require(self.recordings_per_shard >= 1, "recordings_per_shard", "an integer >= 1", self.recordings_per_shard)
        require(1 <= self.jpeg_quality <= 100, "jpeg_quality", "1..100", self.jpeg_quality)
        require_choice(self.frame_layout, "frame_layout", FRAME_LAYOUTS)
        require(8 <= self.fovea_source_width <= 640, "fovea_source_width", "source pixels in 8..640",
                self.fovea_source_width)
        require(0 <= self.dev_fraction and 0 <= self.test_fraction and self.dev_fraction + self.test_fraction < 1,
                "dev_fraction/test_fraction", "non-negative fractions summing below 1",
                (self.dev_fraction, self.test_fraction))


@dataclass
class DataConfig:
    root: str = ""                       # a build_shards output folder
    split: str = "train"                 # train | dev | test
    drop_null_actions: bool = True       # skip decision steps whose action is null (VPT); times never shift
    num_workers: int = 2                 # DataLoader worker processes per rank
    prefetch_factor: int = 2             # batches each DataLoader worker loads ahead
    t_star_jitter: int = 0               # a: train on t* + eps, eps ~ Unif{-a..a} per example (ablation iii); 0 = off
    # issue 18's class-balance flag (1 = off, the paper's uniform draw): every training example whose decision step
    # lies in its event's BPT window (|t - t*| < K: a label other than OW at position 0) is listed this many times,
    # so an epoch draws in-window steps this much more often (never applied to the dev pass)
    window_repeat: int = 1
    # issue 18's rare-key flag (1 = off): every training example whose first button label is a rare class of its
    # task (fewer than rare_button_share of that task's examples: craft's once-per-episode inventory key) is listed
    # this many times, multiplied with window_repeat (never applied to the dev pass)
    rare_button_repeat: int = 1
    rare_button_share: float = 0.05      # a first button label under this share of its task's examples counts as rare
    # issue 18's keyframe flag (1 = off): every training example whose first button label differs from the previous
    # line's, or that starts its recording, is listed this many times (multiplied with the other repeats; never on dev)
    change_repeat: int = 1
    # issue 18's task-balance flag (false = off, the paper's uniform draw over decision steps): after the repeats
    # above, every example of a task is listed round(largest task's count / its task's count) times, so each task
    # holds about the same share of an epoch -- craft's event crops are short (t* ~ 20: a tenth of a 4-task mix's
    # decision steps), so its GUI decisions are drawn a few times where a long-search task's are drawn often
    task_balance: bool = False
    # issue 18's copycat flag (0 = off): each training example shows, with this probability, its current frame in all
    # F slots, so the action cannot be copied from the motion of the earlier frames (never applied to the dev pass)
    history_dropout: float = 0.0
    # issue 18's flag (true = the paper's design): false masks the action targets of steps after t* (the completion
    # head still trains on them), so the policy does not learn the expert's after-completion wandering
    post_event_actions: bool = True
    # issue 18's flag (true = every step's actions are targets): false masks the action targets of every step of a
    # "no event" segment (crop.negatives_per_recording), so a policy's failing rollout recorded with its executed
    # actions trains the completion head only
    no_event_actions: bool = True

    def __post_init__(self) -> None:
        require(self.split in ("train", "dev", "test"), "data.split", "one of ['train', 'dev', 'test']", self.split)
        require(isinstance(self.t_star_jitter, int) and not isinstance(self.t_star_jitter, bool)
                and self.t_star_jitter >= 0, "data.t_star_jitter", "an integer >= 0", self.t_star_jitter)
        require(self.num_workers >= 0, "data.num_workers", "an integer >= 0", self.num_workers)
        require(isinstance(self.window_repeat, int) and not isinstance(self.window_repeat, bool)
                and self.window_repeat >= 1, "data.window_repeat", "an integer >= 1", self.window_repeat)
        require(isinstance(self.rare_button_repeat, int) and not isinstance(self.rare_button_repeat, bool)
                and self.rare_button_repeat >= 1, "data.rare_button_repeat", "an integer >= 1", self.rare_button_repeat)
        require(isinstance(self.change_repeat, int) and not isinstance(self.change_repeat, bool)
                and self.change_repeat >= 1, "data.change_repeat", "an integer >= 1", self.change_repeat)
        require(0.0 <= self.history_dropout < 1.0, "data.history_dropout", "a probability in [0, 1)",
                self.history_dropout)
        require(0.0 < self.rare_button_share < 1.0, "data.rare_button_share", "a share in (0, 1)",
                self.rare_button_share)
