"""``CaBPolicy``: a PaliGemma VLA that predicts, per step, a BPT token, a button token and a mouse token.

Ordered factorisation p(y_t | c_t) p(btn_t | c_t, y_t) p(mouse_t | c_t, y_t, btn_t) over a chunk of
C steps, with the F-frame + instruction prefix attending bidirectionally and the suffix causally
(see ``layout`` and ``attention``). How-ON feeds the (teacher-forced) BPT token to the actions;
How-OFF and the baselines replace it by a placeholder, so only the head and the conditioning
differ between CaB and its comparators.

The vision tower is frozen (no autograd graph at all) unless ``model.freeze_vision`` is false; the
policy applies that switch to the backbone it is given, so every build path (plain, sharded
pretrained, export loader) gets the same trainable set, and export/checkpoints follow
``requires_grad``.
"""

from __future__ import annotations

import contextlib

import torch
from torch import nn

from prismatic_cab.actions.tokenizer import ActionTokenizer
from prismatic_cab.completion.sampling import inverse_cdf
from prismatic_cab.conf.model import ModelConfig
from prismatic_cab.models.attention import additive_mask, positions_from_valid, prefix_lm_allowed
from prismatic_cab.models.backbone import cache_kwarg
from prismatic_cab.models.batch import LossParts, PolicyBatch, PolicyOutput
from prismatic_cab.models.button_heads import build_button_head, button_mode, button_output_layer
from prismatic_cab.models.embeddings import SuffixEmbedding
from prismatic_cab.models.heads import (
    COMPLETION_HEADS,
    grid_gaussian_targets,
    masked_cross_entropy,
    masked_soft_cross_entropy,
)
from prismatic_cab.models.layout import Readout, Segment, SuffixLayout


class CaBPolicy(nn.Module):
    def __init__(self, cfg: ModelConfig, vlm: nn.Module, action_tokenizer: ActionTokenizer) -> None:
        super().__init__()
        self.cfg = cfg
        self.vlm = vlm
        self.action_tokenizer = action_tokenizer
        hidden = vlm.config.text_config.hidden_size
        head_class = COMPLETION_HEADS.get(type(cfg.completion))
        if head_class is None:
            raise ValueError(f"model.completion: no head registered for {type(cfg.completion).__name__}")
        extra = {"label_smoothing": cfg.label_smoothing} if cfg.completion.head_id == "bpt" else {}
        self.completion_head = head_class(cfg.completion, hidden, **extra)
        num_bpt = self.completion_head.vocab.size if cfg.completion.conditions_actions else None
        self.suffix_embed = SuffixEmbedding(hidden, action_tokenizer.num_buttons, action_tokenizer.num_mouse, num_bpt)
        self.button_head = build_button_head(cfg.button_head, hidden, action_tokenizer.buttons)
        self.mouse_head = nn.Linear(hidden, action_tokenizer.num_mouse, bias=False)
        for layer in (button_output_layer(self.button_head), self.mouse_head):  # after both: the old RNG order
            nn.init.normal_(layer.weight, std=0.02)
        self._layouts: dict[int, SuffixLayout] = {}
        self._cache_arg = cache_kwarg(self.decoder)
        if not cfg.freeze_vision:  # build_paligemma froze it (the paper's policy); this run trains it
            for p in self.vision_tower.parameters():
                p.requires_grad_(True)

    # --- backbone pieces -------------------------------------------------------------------------
    @property
    def vision_tower(self) -> nn.Module:
        return self.vlm.model.vision_tower

    @property
    def projector(self) -> nn.Module:
        return self.vlm.model.multi_modal_projector

    @property
    def decoder(self) -> nn.Module:
        return self.vlm.model.language_model

    @property
    def is_bpt(self) -> bool:
        return self.completion_head.kind == "bpt"

    def layout(self, chunk_len: int) -> SuffixLayout:
        if chunk_len not in self._layouts:
            self._layouts[chunk_len] = SuffixLayout.build(chunk_len)
        return self._layouts[chunk_len]

    # --- prefix ----------------------------------------------------------------------------------
    def embed_prefix(self, frames: torch.Tensor, text_ids: torch.Tensor,
                     text_mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, F*N + T, H) prefix embeddings and their (B, F*N + T) segment ids."""
        size = self.vlm.config.vision_config.image_size
        if frames.dim() != 5 or tuple(frames.shape[2:]) != (size, size, 3):
            raise ValueError(f"frames: expected uint8 (B, F, {size}, {size}, 3), got {tuple(frames.shape)}")
        if frames.shape[1] != self.cfg.num_frames:
            raise ValueError(f"frames: expected model.num_frames={self.cfg.num_frames} frames, got {frames.shape[1]}")
        batch, num_frames = frames.shape[:2]
        dtype = self.projector.linear.weight.dtype
        pixels = frames.flatten(0, 1).permute(0, 3, 1, 2).to(dtype) / 127.5 - 1.0  # SigLIP: [-1, 1]
        frozen = torch.no_grad() if self.cfg.freeze_vision else contextlib.nullcontext()
        with frozen:  # a frozen tower keeps no activations for backward
            vision = self.vision_tower(pixel_values=pixels).last_hidden_state
        image = self.projector(vision).view(batch, -1, self.projector.linear.out_features)
        text = self.decoder.embed_tokens(text_ids).to(image.dtype)
        segments = torch.cat([
            torch.full(image.shape[:2], int(Segment.IMAGE), dtype=torch.long, device=image.device),
            torch.where(text_mask.bool(), int(Segment.TEXT), int(Segment.PAD)).to(image.device),
        ], dim=1)
        return torch.cat([image, text], dim=1), segments

    # --- training forward ------------------------------------------------------------------------
    def forward(self, batch: PolicyBatch, bpt_inputs: torch.Tensor | None = None) -> PolicyOutput:
        """Teacher-forced pass; ``bpt_inputs`` = the BPT tokens fed into PHASE_t instead of the labels
        ``batch.bpt_ids`` (scheduled sampling; How-ON only reads them)."""
        layout = self.layout(batch.chunk_len)
        prefix, prefix_segments = self.embed_prefix(batch.frames, batch.text_ids, batch.text_mask)
        phase = batch.bpt_ids if bpt_inputs is None else bpt_inputs
        suffix_ids = layout.token_ids(phase, batch.button_ids, batch.mouse_ids)
        suffix = self.suffix_embed(layout.segments, suffix_ids).to(prefix.dtype)
        segments = torch.cat([prefix_segments, layout.segments.to(prefix.device).expand(prefix.shape[0], -1)], 1)
        mask = additive_mask(prefix_lm_allowed(segments), prefix.dtype)
        hidden = self.decoder(inputs_embeds=torch.cat([prefix, suffix], 1), attention_mask=mask,
                              position_ids=positions_from_valid(segments != int(Segment.PAD)),
                              use_cache=False).last_hidden_state
        suffix_hidden = hidden[:, prefix.shape[1]:]
        read = lambda kind: suffix_hidden[:, layout.positions(kind).to(hidden.device)]  # noqa: E731
        return PolicyOutput(
            completion=self.completion_head(read(Readout.COMPLETION)),
            button_logits=self.button_head(read(Readout.BUTTON)),
            mouse_logits=self.mouse_head(read(Readout.MOUSE)),
        )

    def scheduled_bpt_inputs(self, batch: PolicyBatch, uniforms: torch.Tensor) -> torch.Tensor:
        """PHASE_t inputs under scheduled sampling: per step, with probability ``model.completion.scheduled_sampling``
        a token drawn from the model's own posterior p_t (a first, no-grad teacher-forced pass), else the label.

        ``uniforms`` (B, C, 2) in [0, 1) (``training.scheduled_sampling.scheduled_uniforms``): [..., 0] < p picks
        the sample, [..., 1] draws it by inverse CDF (``completion.sampling.inverse_cdf``, evaluation's rule), so the
        tokens do not depend on batching or devices.
        """
        p = self.cfg.completion.scheduled_sampling if self.is_bpt else 0.0
        if p == 0.0:
            return batch.bpt_ids
        if not self.cfg.completion.conditions_actions:
            raise ValueError("model.completion.scheduled_sampling: needs how_on true (How-OFF feeds no BPT token)")
        if tuple(uniforms.shape) != (*batch.bpt_ids.shape, 2):
            raise ValueError(f"scheduled sampling uniforms: expected {(*batch.bpt_ids.shape, 2)}, "
                             f"got {tuple(uniforms.shape)}")
        with torch.no_grad():
            probs = self(batch).completion.float().softmax(-1)
        picked = uniforms[..., 0].to(device=probs.device, dtype=probs.dtype) < p
        return torch.where(picked, inverse_cdf(probs, uniforms[..., 1].to(probs.device)), batch.bpt_ids)

    def loss(self, output: PolicyOutput, batch: PolicyBatch) -> LossParts:
        """Summed next-token losses per part (completion + button + mouse) with their target counts."""
        step_mask = batch.step_mask.bool()
        parts, extras = self.completion_head.loss(output.completion, batch.bpt_ids, batch.event_offset, step_mask)
        smoothing, action_mask = self.cfg.label_smoothing, self.action_targets(batch)
        parts["button"] = masked_cross_entropy(output.button_logits, batch.button_ids, action_mask, smoothing)
        parts["mouse"] = self.mouse_loss(output.mouse_logits, batch.mouse_ids, action_mask)
        return LossParts(sums={k: v[0] for k, v in parts.items()}, counts={k: v[1] for k, v in parts.items()},
                         extras=extras)

    def mouse_loss(self, logits: torch.Tensor, labels: torch.Tensor,
                   mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The camera token's training loss: one-hot (with ``label_smoothing``) or, with ``camera_target_sigma``,
        against Gaussian targets over the (pitch, yaw) bin grid."""
        if self.cfg.camera_target_sigma > 0:
            camera = self.action_tokenizer.camera   # masked steps' ids are clamped into the grid: their loss is dropped
            targets = grid_gaussian_targets(labels.clamp(0, camera.num_classes - 1), camera.bins_per_axis,
                                            self.cfg.camera_target_sigma)
            return masked_soft_cross_entropy(logits, targets, mask)
        return masked_cross_entropy(logits, labels, mask, self.cfg.label_smoothing)

    def target_count(self, batch: PolicyBatch) -> torch.Tensor:
        """Number of targets ``loss`` will sum over, known before the forward pass (for global normalisation)."""
        step_mask = batch.step_mask.bool()
        completion = self.completion_head.target_weights(batch.event_offset, step_mask).sum()
        return completion + 2 * self.action_targets(batch).sum()

    @staticmethod
    def action_targets(batch: PolicyBatch) -> torch.Tensor:
        """The steps whose button and mouse targets count: carrying targets (step_mask) and not masked by a data flag
        (action_mask), so a caller that narrows step_mask narrows the actions too."""
        return batch.step_mask.bool() & batch.action_mask.bool()

    def button_mode(self, button_logits: torch.Tensor) -> torch.Tensor:
        """Greedy button ids (``models.button_heads.button_mode``: the factorised head's is the per-key mode)."""
        return button_mode(self.button_head, button_logits)

    def completion_score(self, completion: torch.Tensor) -> torch.Tensor:
        """Per-step switching score s_t (BPT: the full triangular kernel over p_t)."""
        return self.completion_head.score(completion)

    # --- inference -------------------------------------------------------------------------------
    def decode_step(self, embeds: torch.Tensor, segments: torch.Tensor, cache, positions: torch.Tensor,
                    key_valid: torch.Tensor | None = None) -> torch.Tensor:
        """Run the decoder over new tokens with a KV cache; ``key_valid`` (B, K) marks attendable keys.

        Without ``key_valid`` this is the prefix pass (bidirectional over ``segments``).
        """
        if key_valid is None:
            mask = additive_mask(prefix_lm_allowed(segments), embeds.dtype)
        else:
            mask = additive_mask(key_valid[:, None, :].expand(-1, embeds.shape[1], -1), embeds.dtype)
        out = self.decoder(inputs_embeds=embeds, attention_mask=mask, position_ids=positions, use_cache=True,
                           **{self._cache_arg: cache})
        return out.last_hidden_state

    @torch.no_grad()
    def cache_prefix(self, prefix: torch.Tensor, segments: torch.Tensor):
        """Encode a prefix once into a KV cache; returns (cache, prefix key mask, prefix length)."""
        from transformers import DynamicCache

        cache = DynamicCache(config=self.decoder.config)
        valid = segments != int(Segment.PAD)
        self.decode_step(prefix, segments, cache, positions_from_valid(valid))
        return cache, valid, prefix.shape[1]

    @torch.no_grad()
    def completion_from_cache(self, cached, batch: PolicyBatch) -> torch.Tensor:
        """Completion outputs of a teacher-forced suffix over a cached prefix (equals ``forward(batch).completion``).

        The cache is cropped back to the prefix first, so one prefix serves many suffixes (evaluation
        re-reads a chunk after each drawn BPT token without re-encoding frames and instruction).
        """
        cache, prefix_valid, prefix_len = cached
        extra = cache.get_seq_length() - prefix_len
        if extra > 0:
            cache.crop(-extra)  # drop the previous suffix (negative = tokens to remove, in this transformers)
        layout = self.layout(batch.chunk_len)
        suffix = self.suffix_embed(layout.segments, layout.token_ids(batch.bpt_ids, batch.button_ids,
                                                                     batch.mouse_ids))
        batch_size, n, device = len(prefix_valid), layout.length, prefix_valid.device
        causal = torch.ones(n, n, dtype=torch.bool, device=device).tril()
        allowed = torch.cat([prefix_valid[:, None, :].expand(-1, n, -1), causal[None].expand(batch_size, -1, -1)], 2)
        suffix_valid = torch.ones(batch_size, n, dtype=torch.bool, device=device)
        positions = positions_from_valid(torch.cat([prefix_valid, suffix_valid], 1))[:, prefix_len:]
        dtype = self.projector.linear.weight.dtype
        hidden = self.decoder(inputs_embeds=suffix.to(dtype), attention_mask=additive_mask(allowed, dtype),
                              position_ids=positions, use_cache=True, **{self._cache_arg: cache}).last_hidden_state
        return self.completion_head(hidden[:, layout.positions(Readout.COMPLETION).to(device)])

    @torch.no_grad()
    def predict(self, frames: torch.Tensor, text_ids: torch.Tensor, text_mask: torch.Tensor, **kwargs):
        """BPT posterior of the current step and an action chunk (see ``models.inference.predict``)."""
        from prismatic_cab.models.inference import predict

        return predict(self, frames, text_ids, text_mask, **kwargs)

    # --- bookkeeping -----------------------------------------------------------------------------
    def module_groups(self) -> dict[str, nn.Module]:
        """Named parts of the model (for parameter reports, sharding and export)."""
        return {
            "vision_tower": self.vision_tower,
            "projector": self.projector,
            "text_embedding": self.decoder.embed_tokens,  # tied with the frozen text head
            "decoder_layers": self.decoder.layers,
            "final_norm": self.decoder.norm,
            "suffix_embeddings": self.suffix_embed,
            "completion_head": self.completion_head,
            "button_head": self.button_head,
            "mouse_head": self.mouse_head,
        }
