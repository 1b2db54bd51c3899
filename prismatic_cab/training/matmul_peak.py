"""This machine's dense fp32 matmul FLOP/s, measured in the run itself: the denominator of CPU training efficiency.

Why measured, not looked up: a CPU has no datasheet peak that a PyTorch training step could approach, and a
shared lab box's speed changes from hour to hour. The trainer times ``torch.matmul`` of two large fp32
matrices with the run's own thread setting once at start-up (``measure_matmul_flops``) and reports
``flops_efficiency`` = achieved training FLOP/s (``models.accounting.flops_per_token`` x tokens/s) over it:
how much of what this box's BLAS does on one big GEMM the training step gets. On GPUs ``mfu`` against the
datasheet's bf16 peak is reported instead (``metrics.peak_flops``).
"""

from __future__ import annotations

import time

import torch

#: square matrix size and timed repetitions (one warm-up first): ~1.7 GFLOP per product, ~0.1-0.5 s in all
MATMUL_SIZE = 768
MATMUL_REPEATS = 6


def measure_matmul_flops(size: int = MATMUL_SIZE, repeats: int = MATMUL_REPEATS) -> float:
    """Best-of-``repeats`` FLOP/s of one fp32 ``size`` x ``size`` matmul on the CPU (2 n^3 FLOPs each)."""
    generator = torch.Generator().manual_seed(0)   # never touches the global RNG streams
    a = torch.randn(size, size, generator=generator)
    b = torch.randn(size, size, generator=generator)
    torch.matmul(a, b)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        torch.matmul(a, b)
        best = min(best, time.perf_counter() - start)
    return 2.0 * size ** 3 / best
