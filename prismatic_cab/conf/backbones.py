"""Backbone registry: which PaliGemma to build, and from where (pretrained weights or seeded random init).

``paligemma-3b-pt-224`` holds the real shapes (so it can be built on the ``meta`` device with no
download) and loads weights from a local folder or the hub. ``paligemma-tiny`` is a seeded
random-init PaliGemma small enough to train on a CPU in seconds, with a byte-level text tokenizer,
so tests and the demo need no network at all.
"""

from __future__ import annotations

from dataclasses import dataclass

from draccus import ChoiceRegistry

from prismatic_cab.conf.validation import require, require_choice

ATTN_IMPLEMENTATIONS = ("sdpa", "eager")  # flash-attention cannot express the prefix-LM mask


@dataclass
class BackboneConfig(ChoiceRegistry):
    attn_implementation: str = "sdpa"        # "sdpa" | "eager"; attention kernel of the vision and text towers

    @classmethod
    def default_choice_name(cls) -> str:
        return "paligemma-tiny"

    @property
    def backbone_id(self) -> str:
        return self.get_choice_name(type(self))

    def __post_init__(self) -> None:
        require_choice(self.attn_implementation, "model.backbone.attn_implementation", ATTN_IMPLEMENTATIONS)


@BackboneConfig.register_subclass("paligemma-3b-pt-224")
@dataclass
class PaliGemma3BConfig(BackboneConfig):
    pretrained: str = "google/paligemma-3b-pt-224"   # local folder or hub id of the HF checkpoint
    load_weights: bool = True                        # False: random init with the real shapes (meta/shape checks)
    tokenizer: str = ""                              # HF tokenizer folder/id; "" = same as `pretrained`
    local_files_only: bool = False                   # hub ids: never download, use the local HF cache (offline)

    # The released checkpoint's shapes (google/paligemma-3b-pt-224 config.json); checked on load.
    image_size: int = 224                # input frame size in pixels (square)
    patch_size: int = 14                 # vision patch size in pixels
    vision_hidden_size: int = 1152       # vision tower width
    vision_num_layers: int = 27          # vision tower depth
    vision_num_heads: int = 16           # vision attention heads
    vision_intermediate_size: int = 4304  # vision MLP width
    text_hidden_size: int = 2048         # decoder width
    text_num_layers: int = 18            # decoder depth
    text_num_heads: int = 8              # decoder query heads
    text_num_kv_heads: int = 1           # decoder key/value heads (grouped-query attention)
    text_head_dim: int = 256             # decoder head dimension
    text_intermediate_size: int = 16384  # decoder MLP width
    text_vocab_size: int = 257216        # text vocabulary size
    image_token_index: int = 257152      # token id of the <image> placeholder
    init_seed: int = 0                               # seed of the random init when load_weights is False

    def __post_init__(self) -> None:
        super().__post_init__()
        require(bool(self.pretrained), "model.backbone.pretrained", "a local folder or hub id", self.pretrained)


@BackboneConfig.register_subclass("paligemma-tiny")
@dataclass
class PaliGemmaTinyConfig(BackboneConfig):
    image_size: int = 224                # frames stay 224x224 so data is shared with the 3B config
    patch_size: int = 32                 # 7x7 = 49 vision tokens per frame
    vision_hidden_size: int = 32         # vision tower width
    vision_num_layers: int = 1           # vision tower depth
    vision_num_heads: int = 2            # vision attention heads
    vision_intermediate_size: int = 64   # vision MLP width
    text_hidden_size: int = 64           # decoder width
    text_num_layers: int = 2             # decoder depth
    text_num_heads: int = 2              # decoder query heads
    text_num_kv_heads: int = 1           # decoder key/value heads (grouped-query attention)
    text_head_dim: int = 32              # decoder head dimension
    text_intermediate_size: int = 128    # decoder MLP width
    init_seed: int = 0                   # the random init is a pure function of this seed

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("image_size", "patch_size", "vision_hidden_size", "vision_num_layers", "vision_num_heads",
                     "vision_intermediate_size", "text_hidden_size", "text_num_layers", "text_num_heads",
                     "text_num_kv_heads", "text_head_dim", "text_intermediate_size"):
            value = getattr(self, name)
            require(isinstance(value, int) and value > 0, f"model.backbone.{name}", "a positive integer", value)
        require(self.image_size % self.patch_size == 0, "model.backbone.patch_size",
                f"a divisor of image_size={self.image_size}", self.patch_size)
        require(self.vision_hidden_size % self.vision_num_heads == 0, "model.backbone.vision_num_heads",
                f"a divisor of vision_hidden_size={self.vision_hidden_size}", self.vision_num_heads)
        require(self.text_num_heads % self.text_num_kv_heads == 0, "model.backbone.text_num_kv_heads",
                f"a divisor of text_num_heads={self.text_num_heads}", self.text_num_kv_heads)


@BackboneConfig.register_subclass("paligemma-testbed")
@dataclass
class PaliGemmaTestbedConfig(PaliGemmaTinyConfig):
    """The testbed model sized to learn from pixels on a 2-core CPU (issue 18's sweep chose these sizes; see the
    README "A testbed backbone that learns"): 112 px frames in 14 px patches (64 tokens per frame), a 4-layer
    96-wide vision tower that trains (configs set ``freeze_vision: false``: a random frozen tower is only a random
    projection), a 2-layer 128-wide decoder. Same builder and byte tokenizer as ``paligemma-tiny``."""

    image_size: int = 112                # input frame size in pixels (square)
    patch_size: int = 14                 # vision patch size in pixels
    vision_hidden_size: int = 96         # vision tower width
    vision_num_layers: int = 4           # vision tower depth
    vision_num_heads: int = 4            # vision attention heads
    vision_intermediate_size: int = 192  # vision MLP width
    text_hidden_size: int = 128          # decoder width
    text_num_layers: int = 2             # decoder depth
    text_num_heads: int = 4              # decoder query heads
    text_num_kv_heads: int = 1           # decoder key/value heads (grouped-query attention)
    text_head_dim: int = 32              # decoder head dimension
    text_intermediate_size: int = 256    # decoder MLP width


@BackboneConfig.register_subclass("paligemma-tiny-wide")
@dataclass
class PaliGemmaTinyWideConfig(PaliGemmaTinyConfig):
    """``paligemma-tiny`` at twice the width (issue 18's acting lever, docs/results/testbed_sweep.md, twelfth
    session): the same 224 px frames in 32 px patches, so it reads the same shards, with a 64-wide vision tower and a
    128-wide decoder of 4 heads. On the 4-task acting rows it lifted greedy Single-SR from 19/64 to 30/64 at equal
    steps (craft 12 -> 16 of 16, its GUI clicks read), with 2.2x the parameters and 2.8x the FLOPs per token (its
    samples/s beside the tiny model's, in one run: the ``full`` study's select table)."""

    vision_hidden_size: int = 64         # vision tower width
    vision_intermediate_size: int = 128  # vision MLP width
    text_hidden_size: int = 128          # decoder width
    text_num_heads: int = 4              # decoder query heads
    text_intermediate_size: int = 256    # decoder MLP width
