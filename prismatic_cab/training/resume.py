"""What a resume may change: execution settings freely, training fields only when listed in ``--resume_overrides``.

Why: ``--optimizer.lr 0.1`` on resume jumped the lr from 5e-6 to 0.0345 and a changed
``--max_steps`` silently re-planned the cosine schedule. A resumed run must be the run that was
started, so every field that changes what is computed (optimizer, schedule, batch, data split,
seed, precision, ...) must equal the checkpoint's config, unless the user names it explicitly
(``--resume_overrides '[max_steps, optimizer.lr]'``); what was changed is logged. Fields that only
say *how* or *where* the same run executes (world layout, per-device batch, workers, paths,
logging, checkpoint cadence) may differ. The model config and optimizer type are never
overridable: the checkpoint's tensors are only valid for them (``checkpoint.check_compatible``).
"""

from __future__ import annotations

#: fields (dotted, or a section prefix ending in '.') that do not change the computation of the run.
EXECUTION_FIELDS = (
    "run_dir", "resume", "resume_overrides", "overwrite", "data_root", "data.root", "data.num_workers",
    "data.prefetch_factor", "per_device_batch_size", "device", "backend", "activation_checkpointing",
    "reshard_after_forward", "replicate_degree", "log_interval", "save_interval", "keep_last", "wandb.",
    "lease_timeout_s", "dev_shards", "dev_split", "dev_interval", "dev_examples",   # what is logged / how it is held
)
NEVER_OVERRIDABLE = ("model.", "optimizer.type")


class ResumeError(ValueError):
    pass


def flatten(tree: object, prefix: str = "") -> dict[str, object]:
    if isinstance(tree, dict):
        out: dict[str, object] = {}
        for key, value in tree.items():
            out.update(flatten(value, f"{prefix}{key}."))
        return out
    return {prefix[:-1]: list(tree) if isinstance(tree, tuple) else tree}


def _matches(name: str, patterns) -> bool:
    return any(name == p or (p.endswith(".") and name.startswith(p)) or name.startswith(p + ".") for p in patterns)


def resume_changes(saved: dict, current: dict, overrides: list[str], where: str) -> list[str]:
    """Check a resume's config against the checkpoint's; returns the allowed changes as log lines.

    ``saved``/``current`` are ``draccus.encode``d configs. Raises ``ResumeError`` naming the first
    changed training field that ``overrides`` does not list, or an override that is not a field.
    """
    old, new = flatten(saved), flatten(current)
    for name in overrides:
        if not any(key == name or key.startswith(name + ".") for key in new):
            raise ResumeError(f"resume_overrides: {name!r} is not a config field (e.g. 'max_steps', 'optimizer.lr')")
        if _matches(name, NEVER_OVERRIDABLE):
            raise ResumeError(f"resume_overrides: {name!r} cannot change on resume (the checkpoint's weights and "
                              f"optimizer state are only valid for it); start a new run")
    changed = []
    for key in sorted(set(old) | set(new)):
        if _matches(key, EXECUTION_FIELDS) or old.get(key) == new.get(key):
            continue
        if not _matches(key, overrides):
            raise ResumeError(f"{where}: {key} is {old.get(key)!r} in the checkpoint, {new.get(key)!r} now; a resume "
                              f"keeps the run's training fields (pass --resume_overrides '[{key}]' to change it)")
        changed.append(f"{key}: {old.get(key)!r} -> {new.get(key)!r}")
    return changed
