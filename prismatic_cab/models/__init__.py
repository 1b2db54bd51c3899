"""The CaB policy on a PaliGemma backbone, its token layout, mask, heads and inference."""

from prismatic_cab.models.batch import LossParts, PolicyBatch, PolicyOutput, Prediction
from prismatic_cab.models.layout import Readout, Segment, SuffixLayout
from prismatic_cab.models.materialize import get_action_tokenizer, get_policy, get_text_tokenizer
from prismatic_cab.models.policy import CaBPolicy

__all__ = ["LossParts", "PolicyBatch", "PolicyOutput", "Prediction", "Readout", "Segment", "SuffixLayout",
           "CaBPolicy", "get_action_tokenizer", "get_policy", "get_text_tokenizer"]
