"""Data: batches for the policy (synthetic until the VPT pipeline lands)."""

from prismatic_cab.data.synthetic import synthetic_batch

__all__ = ["synthetic_batch"]
