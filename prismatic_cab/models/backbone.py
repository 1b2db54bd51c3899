"""Builds the PaliGemma backbone (HF ``transformers``) and applies the paper's freezing policy.

Frozen: the SigLIP vision tower, the text token embedding and the tied text head (the text head
stays uncontaminated by action losses). Trained: decoder blocks, final norm and the projector.
We use the HF modules directly (vision tower, projector, Gemma decoder) and feed the decoder our
own ``inputs_embeds`` and 4-D mask, so no text token is ever repurposed as an action.
"""

from __future__ import annotations

import contextlib
import inspect
from pathlib import Path

import torch
from torch import nn
from transformers import PaliGemmaConfig, PaliGemmaForConditionalGeneration

from prismatic_cab.conf.backbones import BackboneConfig, PaliGemma3BConfig, PaliGemmaTinyConfig
from prismatic_cab.models.text import ByteTokenizer, HFTextTokenizer, TextTokenizer

# Fields of PaliGemma3BConfig checked against a loaded checkpoint: (our field, hf getter).
_CHECKED_SHAPES = {
    "vision_hidden_size": lambda c: c.vision_config.hidden_size,
    "vision_num_layers": lambda c: c.vision_config.num_hidden_layers,
    "patch_size": lambda c: c.vision_config.patch_size,
    "image_size": lambda c: c.vision_config.image_size,
    "text_hidden_size": lambda c: c.text_config.hidden_size,
    "text_num_layers": lambda c: c.text_config.num_hidden_layers,
    "text_vocab_size": lambda c: c.text_config.vocab_size,
}


def paligemma_hf_config(cfg: BackboneConfig, text_vocab_size: int | None = None) -> PaliGemmaConfig:
    """The HF config for a backbone id, built in code (no download)."""
    vocab = getattr(cfg, "text_vocab_size", None) or text_vocab_size
    if vocab is None:
        raise ValueError(f"backbone {cfg.backbone_id!r} needs a text vocabulary size")
    image_token = getattr(cfg, "image_token_index", vocab)
    vision = dict(
        model_type="siglip_vision_model", hidden_size=cfg.vision_hidden_size,
        intermediate_size=cfg.vision_intermediate_size,
        num_hidden_layers=cfg.vision_num_layers, num_attention_heads=cfg.vision_num_heads, patch_size=cfg.patch_size,
        image_size=cfg.image_size, vision_use_head=False, projection_dim=cfg.text_hidden_size,
    )
    text = dict(
        model_type="gemma", hidden_size=cfg.text_hidden_size, intermediate_size=cfg.text_intermediate_size,
        num_hidden_layers=cfg.text_num_layers, num_attention_heads=cfg.text_num_heads,
        num_key_value_heads=cfg.text_num_kv_heads, head_dim=cfg.text_head_dim, vocab_size=vocab,
        hidden_activation="gelu_pytorch_tanh",
    )
    hf = PaliGemmaConfig(vision_config=vision, text_config=text, image_token_index=image_token,
                         projection_dim=cfg.text_hidden_size, hidden_size=cfg.text_hidden_size, vocab_size=vocab)
    hf._attn_implementation = cfg.attn_implementation
    hf.text_config._attn_implementation = cfg.attn_implementation
    hf.vision_config._attn_implementation = cfg.attn_implementation
    return hf


def build_text_tokenizer(cfg: BackboneConfig) -> TextTokenizer:
    if isinstance(cfg, PaliGemmaTinyConfig):
        return ByteTokenizer()
    if isinstance(cfg, PaliGemma3BConfig):
        return HFTextTokenizer(cfg.tokenizer or cfg.pretrained)
    raise ValueError(f"no text tokenizer registered for backbone {cfg.backbone_id!r}")


def build_paligemma(cfg: BackboneConfig, device: torch.device | str | None = None) -> PaliGemmaForConditionalGeneration:
    """Pretrained weights, or a random init that is a pure function of ``cfg.init_seed``.

    On the ``meta`` device nothing is allocated or downloaded (shape, count and memory checks).
    """
    device = torch.device(device) if device is not None else torch.device("cpu")
    if isinstance(cfg, PaliGemma3BConfig) and cfg.load_weights and device.type != "meta":
        model = _load_pretrained(cfg, device)
    else:
        vocab = None if isinstance(cfg, PaliGemma3BConfig) else ByteTokenizer.vocab_size
        hf_config = paligemma_hf_config(cfg, vocab)
        with seeded(cfg.init_seed, enabled=device.type != "meta"), device:
            model = PaliGemmaForConditionalGeneration(hf_config)
    freeze_backbone(model)
    return model


def _load_pretrained(cfg: PaliGemma3BConfig, device: torch.device) -> PaliGemmaForConditionalGeneration:
    """The plain (single-process, full model) load; sharded training uses ``training/sharded_load.py``."""
    source = cfg.pretrained
    local = Path(source).expanduser()
    model = PaliGemmaForConditionalGeneration.from_pretrained(
        str(local) if local.is_dir() else source, attn_implementation=cfg.attn_implementation, dtype=torch.float32,
        local_files_only=cfg.local_files_only,
    ).to(device)
    check_checkpoint_config(model.config, cfg, source)
    return model


def check_checkpoint_config(hf_config: PaliGemmaConfig, cfg: PaliGemma3BConfig, source: str) -> None:
    """Refuse a checkpoint whose shapes differ from the config, naming the field."""
    for field, getter in _CHECKED_SHAPES.items():
        if getter(hf_config) != getattr(cfg, field):
            raise ValueError(f"checkpoint {source}: {field} is {getter(hf_config)}, config expects "
                             f"model.backbone.{field}={getattr(cfg, field)}")


# what a sharded load needs from a hub snapshot (weights, configs, tokenizer)
_SNAPSHOT_PATTERNS = ["*.json", "*.safetensors", "*.model", "*.txt"]


def pretrained_folder(cfg: PaliGemma3BConfig, download: bool) -> Path:
    """The local folder of ``model.backbone.pretrained``: the folder itself, or the hub snapshot in the HF cache.

    ``download`` False only looks in the cache (the other ranks of a node, after its local rank 0
    downloaded); ``model.backbone.local_files_only`` never downloads at all.
    """
    local = Path(cfg.pretrained).expanduser()
    if local.is_dir():
        return local
    from huggingface_hub import snapshot_download

    try:
        return Path(snapshot_download(cfg.pretrained, allow_patterns=_SNAPSHOT_PATTERNS,
                                      local_files_only=cfg.local_files_only or not download))
    except Exception as err:  # network, auth (gated repo), or not in the cache
        raise ValueError(f"model.backbone.pretrained: cannot get {cfg.pretrained!r} "
                         f"({'cache only' if cfg.local_files_only or not download else 'download'}): {err}") from err


def freeze_backbone(model: PaliGemmaForConditionalGeneration) -> None:
    """Vision tower, text embedding and (tied) text head never train; everything else may."""
    for p in model.parameters():
        p.requires_grad_(True)
    for module in (model.model.vision_tower, model.model.language_model.embed_tokens, model.lm_head):
        for p in module.parameters():
            p.requires_grad_(False)
    model.model.vision_tower.eval()


@contextlib.contextmanager
def seeded(seed: int, enabled: bool = True):
    """Run a block under a fixed torch seed without disturbing the caller's RNG stream."""
    if not enabled:
        yield
        return
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        yield


def cache_kwarg(decoder: nn.Module) -> str:
    """Name of the KV-cache argument of the HF decoder (``cache`` in new transformers, else ``past_key_values``)."""
    params = inspect.signature(decoder.forward).parameters
    return "cache" if "cache" in params else "past_key_values"
