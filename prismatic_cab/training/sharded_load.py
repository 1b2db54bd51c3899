"""Pretrained weights without a full model per rank: build on ``meta``, ``fully_shard``, read only this rank's rows.

The plain path (``from_pretrained`` then shard) holds the whole fp32 model on every rank during
start-up: 8 local ranks x 3B x 4 bytes = ~94 GB of host RAM. Here each rank allocates only its
FSDP2 shards (``to_empty``) and fills them from the HF safetensors folder with row-range file reads
(``models/safetensors_rows.py``; FSDP2 shards dim 0, so a rank's share of a tensor is one byte
range). Chosen over a rank-0 full state dict + ``set_model_state_dict(broadcast_from_rank0=True)``
because rank 0 would still hold the full model (peak 1x on that rank), and over DCP's
``HuggingFaceStorageReader`` because transformers writes PaliGemma under legacy key names
(``language_model.model.*``) that must be mapped either way, and a direct reader keeps that mapping
explicit and the reads page-cache only.

Traps (reported against torchtitan, verl, torchtune), each handled and tested:
- tied embeddings: ``to_empty`` can re-create a shared parameter once per module, untying Gemma's
  text embedding and head (torch 2.13's FSDP2 keeps the tie; it is checked and restored if not,
  in the direction FSDP2 tracks: the head takes the embedding's Parameter).
- non-persistent buffers (rotary ``inv_freq``, Gemma's ``embed_scale``, SigLIP's ``position_ids``)
  are neither in the checkpoint nor kept by ``to_empty``: they are computed by transformers' own
  ``_init_weights`` (of the nearest ``PreTrainedModel``: SigLIP's, Gemma's) while the parameters are
  still ``meta`` (so nothing else is touched), checked
  against a sentinel, and put back after ``to_empty``.
- the new CaB modules (BPT/button/mouse embeddings and heads) get exactly the plain path's init
  (``backbone.init_seed + 1``), built small on the target device and copied row-wise.
- one download per node: local rank 0 fetches a hub id into the HF cache while the other local
  ranks wait, then read the same snapshot (``model.backbone.local_files_only`` never downloads).
"""

from __future__ import annotations

import torch
import torch.distributed as dist
from torch.distributed.tensor import DTensor
from torch.distributed.tensor._utils import compute_local_shape_and_global_offset
from transformers import PaliGemmaConfig, PreTrainedModel

from prismatic_cab.conf.backbones import PaliGemma3BConfig
from prismatic_cab.conf.model import ModelConfig
from prismatic_cab.models import get_policy
from prismatic_cab.models.backbone import check_checkpoint_config, pretrained_folder, seeded
from prismatic_cab.models.materialize import get_action_tokenizer
from prismatic_cab.models.policy import CaBPolicy
from prismatic_cab.models.safetensors_rows import SafetensorsFolder

# our module names (inside ``policy.vlm``) -> the legacy names transformers writes PaliGemma checkpoints under
_LEGACY_PREFIXES = (("model.language_model.", "language_model.model."), ("model.vision_tower.", "vision_tower."),
                    ("model.multi_modal_projector.", "multi_modal_projector."), ("lm_head.", "language_model.lm_head."))


def loads_sharded(model_cfg: ModelConfig) -> bool:
    """Whether this config's backbone comes from a pretrained checkpoint (the case the sharded path is for)."""
    backbone = model_cfg.backbone
    return isinstance(backbone, PaliGemma3BConfig) and backbone.load_weights


def checkpoint_key(name: str, folder: SafetensorsFolder) -> str | None:
    if name in folder:
        return name
    for ours, legacy in _LEGACY_PREFIXES:
        if name.startswith(ours) and legacy + name[len(ours):] in folder:
            return legacy + name[len(ours):]
    return None


def node_local_snapshot(cfg: PaliGemma3BConfig, local_rank: int):
    """The checkpoint folder; a hub id is downloaded once per node (local rank 0) while the others wait."""
    error = None
    if local_rank == 0:
        try:
            pretrained_folder(cfg, download=True)
        except ValueError as err:
            error = err
    failed = torch.tensor([0 if error is None else 1])
    dist.all_reduce(failed)  # gloo-safe CPU tensor; every rank learns whether any node failed
    if error is not None:
        raise error
    if int(failed):
        raise ValueError(f"model.backbone.pretrained: another node could not get {cfg.pretrained!r} (see its log)")
    return pretrained_folder(cfg, download=False)


def rows_of(t: torch.Tensor) -> tuple[int, int]:
    """(first row, number of rows) of this rank's dim-0 shard of ``t`` (everything for a plain tensor)."""
    if not isinstance(t, DTensor):
        return 0, (t.shape[0] if t.dim() else 1)
    shape, offset = compute_local_shape_and_global_offset(t.shape, t.device_mesh, t.placements)
    return (int(offset[0]), int(shape[0])) if t.dim() else (0, 1)


def local_of(t: torch.Tensor) -> torch.Tensor:
    return t.to_local() if isinstance(t, DTensor) else t


@torch.no_grad()
def non_persistent_buffers(vlm) -> dict[tuple[str, str], torch.Tensor]:
    """Values of the backbone's non-persistent buffers, computed by transformers' init while parameters are meta."""
    values = {}
    for module_name, module in vlm.named_modules():
        names = sorted(module._non_persistent_buffers_set)
        if not names:
            continue
        for name in names:
            buf = module._buffers[name]
            sentinel = torch.full(buf.shape, -1 if not buf.is_floating_point() else float("nan"), dtype=buf.dtype)
            module._buffers[name] = sentinel
        _owner(vlm, module_name)._init_weights(module)  # parameters are meta: only the buffers get values
        for name in names:
            buf = module._buffers[name]
            unset = torch.isnan(buf).any() if buf.is_floating_point() else (buf == -1).any()
            if bool(unset):
                raise ValueError(f"sharded load: no initialiser for non-persistent buffer {module_name}.{name} "
                                 f"({type(module).__name__}); use the plain load for this backbone")
            values[(module_name, name)] = buf.clone()
    return values


def _owner(vlm, module_name: str):
    """The nearest enclosing transformers ``PreTrainedModel`` (whose ``_init_weights`` knows this module)."""
    parts = module_name.split(".") if module_name else []
    for depth in range(len(parts), -1, -1):
        candidate = vlm.get_submodule(".".join(parts[:depth]))
        if isinstance(candidate, PreTrainedModel):
            return candidate
    raise ValueError(f"sharded load: {module_name} is not inside a transformers PreTrainedModel")


@torch.no_grad()
def load_backbone_shards(vlm, folder: SafetensorsFolder, source: str) -> None:
    """Fill this rank's rows of every backbone parameter (and persistent buffer) from the checkpoint."""
    seen, missing = set(), []
    tensors = [(n, p) for n, p in vlm.named_parameters(remove_duplicate=True)]
    tensors += [(n, b) for n, b in vlm.named_buffers() if n.rsplit(".", 1)[-1] not in _non_persistent_names(vlm, n)]
    for name, tensor in tensors:
        if id(tensor) in seen:
            continue
        seen.add(id(tensor))
        key = checkpoint_key(name, folder)
        if key is None:
            missing.append(name)
            continue
        if folder.shape(key) != tuple(tensor.shape):
            raise ValueError(f"checkpoint {source}: {key} has shape {folder.shape(key)}, the model expects "
                             f"{tuple(tensor.shape)} for {name}")
        start, count = rows_of(tensor)
        local = local_of(tensor)
        if count:
            local.copy_(folder.read_rows(key, start, start + count).reshape(local.shape))
    if missing:
        raise ValueError(f"checkpoint {source}: no tensor for {len(missing)} backbone weights, e.g. {missing[:3]}")


def _non_persistent_names(vlm, buffer_name: str) -> set[str]:
    module_name = buffer_name.rsplit(".", 1)[0] if "." in buffer_name else ""
    return vlm.get_submodule(module_name)._non_persistent_buffers_set


@torch.no_grad()
def copy_new_modules(policy: CaBPolicy, model_cfg: ModelConfig, device: torch.device) -> None:
    """The CaB modules outside the backbone, initialised exactly as ``get_policy`` does, copied into the shards."""
    with seeded(model_cfg.backbone.init_seed + 1, enabled=True), device:
        fresh = CaBPolicy(model_cfg, policy.vlm, get_action_tokenizer(model_cfg))  # reuses the (sharded) backbone
    fresh_tensors = {**dict(fresh.named_parameters()), **dict(fresh.named_buffers())}
    for name, tensor in [*policy.named_parameters(), *policy.named_buffers()]:
        if name.startswith("vlm."):
            continue
        source = fresh_tensors[name]
        start, count = rows_of(tensor)
        local_of(tensor).copy_(source[start:start + count] if source.dim() else source)


def tie_embeddings(policy: CaBPolicy, hf_config: PaliGemmaConfig) -> None:
    """Gemma ties its text head to the embedding; ``to_empty`` makes them two tensors, so re-tie them."""
    if not hf_config.text_config.tie_word_embeddings:
        return
    embed, head = policy.decoder.embed_tokens, policy.vlm.lm_head
    if head.weight is not embed.weight:
        head.weight = embed.weight


def build_sharded_pretrained(model_cfg: ModelConfig, ctx, shard_model) -> tuple[CaBPolicy, str]:
    """The policy sharded by ``shard_model(policy) -> precision``, pretrained weights read row-wise per rank."""
    backbone = model_cfg.backbone
    folder_path = node_local_snapshot(backbone, ctx.local_rank)
    hf_config = PaliGemmaConfig.from_pretrained(str(folder_path))
    check_checkpoint_config(hf_config, backbone, backbone.pretrained)
    folder = SafetensorsFolder(folder_path)
    policy = get_policy(model_cfg, device="meta")
    buffers = non_persistent_buffers(policy.vlm)
    precision = shard_model(policy)
    policy.to_empty(device=ctx.device)
    for (module_name, name), value in buffers.items():
        policy.vlm.get_submodule(module_name)._buffers[name] = value.to(ctx.device)
    tie_embeddings(policy, hf_config)
    load_backbone_shards(policy.vlm, folder, backbone.pretrained)
    copy_new_modules(policy, model_cfg, ctx.device)
    return policy, precision
