"""Parameter and sequence accounting of a policy, computed from the built modules (works on ``meta``)."""

from __future__ import annotations

from prismatic_cab.models.policy import CaBPolicy


def parameter_counts(policy: CaBPolicy) -> dict[str, object]:
    """Unique parameters (tied text head counted once): total / trainable / frozen / by module."""
    seen: set[int] = set()

    def count(params, trainable: bool | None = None) -> int:
        n = 0
        for p in params:
            if id(p) in seen or (trainable is not None and p.requires_grad != trainable):
                continue
            seen.add(id(p))
            n += p.numel()
        return n

    by_module = {name: count(module.parameters()) for name, module in policy.module_groups().items()}
    other = count(policy.parameters())  # anything outside the named groups (must be zero)
    if other:
        by_module["other"] = other
    unique = {id(p): p for p in policy.parameters()}.values()
    trainable = sum(p.numel() for p in unique if p.requires_grad)
    total = sum(p.numel() for p in unique)
    return {"total": total, "trainable": trainable, "frozen": total - trainable, "by_module": by_module}


def image_tokens_per_frame(policy: CaBPolicy) -> int:
    vision = policy.vlm.config.vision_config
    return (vision.image_size // vision.patch_size) ** 2


def sequence_counts(policy: CaBPolicy) -> dict[str, int]:
    """Token counts of the prefix (frames + instruction) and the suffix (START + 3 tokens per step)."""
    per_frame = image_tokens_per_frame(policy)
    image = per_frame * policy.cfg.num_frames
    train_suffix = policy.layout(policy.cfg.chunk_len).length
    infer_suffix = policy.layout(policy.cfg.inference_chunk_len).length
    return {
        "image_tokens_per_frame": per_frame,
        "image_tokens": image,
        "text_tokens_max": policy.cfg.max_text_len,
        "prefix_tokens_max": image + policy.cfg.max_text_len,
        "suffix_tokens_train": train_suffix,
        "suffix_tokens_inference": infer_suffix,
        "total_tokens_max": image + policy.cfg.max_text_len + train_suffix,
    }


def flops_per_token(policy: CaBPolicy) -> float:
    """Training FLOPs per sequence token: 6N for trained decoder/projector weights (forward + both backward
    matmuls), 2N for a frozen vision tower's forward (6N when ``model.freeze_vision`` is false), spread
    over the sequence's tokens (approximate)."""
    groups = policy.module_groups()
    n = lambda name: sum(p.numel() for p in groups[name].parameters())  # noqa: E731
    trained = n("decoder_layers") + n("projector")
    vision = n("vision_tower")
    return 6.0 * trained + (2.0 if policy.cfg.freeze_vision else 6.0) * vision
