"""Optimizer factory: ``--optimizer.type`` -> one of our FSDP2-correct optimizers (unknown ids fail loudly)."""

from __future__ import annotations

from torch import nn

from prismatic_cab.conf.training import AdafactorConfig, AdamWConfig, ApolloConfig, OptimizerConfig
from prismatic_cab.training.optim.adafactor import Adafactor
from prismatic_cab.training.optim.adamw import AdamW
from prismatic_cab.training.optim.apollo import Apollo
from prismatic_cab.training.optim.groups import parameter_groups


def _adamw(cfg: AdamWConfig, model: nn.Module):
    return AdamW(parameter_groups(model, cfg.weight_decay), lr=cfg.lr, betas=cfg.betas, eps=cfg.eps)


def _adafactor(cfg: AdafactorConfig, model: nn.Module):
    return Adafactor(parameter_groups(model, cfg.weight_decay), lr=cfg.lr, beta2_decay=cfg.beta2_decay,
                     eps=(None, cfg.eps2))


def _apollo(cfg: ApolloConfig, model: nn.Module):
    groups = parameter_groups(model, cfg.weight_decay, projected_rank=cfg.rank_for)
    return Apollo(groups, lr=cfg.lr, betas=cfg.betas, eps=cfg.eps, scale_type=cfg.scale_type, scale=cfg.scale,
                  update_proj_gap=cfg.update_proj_gap, seed=cfg.proj_seed)


OPTIMIZERS = {"adamw": _adamw, "adafactor": _adafactor, "apollo": _apollo, "apollo-mini": _apollo}


def get_optimizer(cfg: OptimizerConfig, model: nn.Module):
    if cfg.optimizer_id not in OPTIMIZERS:
        raise ValueError(f"optimizer.type: unknown id {cfg.optimizer_id!r}; expected one of {sorted(OPTIMIZERS)}")
    return OPTIMIZERS[cfg.optimizer_id](cfg, model)
