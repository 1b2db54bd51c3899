"""Optimizers that are correct on FSDP2 (DTensor, dim-0 sharded) parameters, plus grouping and schedule."""
