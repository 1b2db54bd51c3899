"""Training: process groups, FSDP2 sharding, optimizers, checkpoints, metrics and the training strategies."""
