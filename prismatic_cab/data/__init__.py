"""Data: VPT recordings -> first-success events -> crop segments -> shards -> a resumable loader.

Submodules are imported where used, so shard-building worker processes never import torch.
"""
