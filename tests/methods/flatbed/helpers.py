"""Tiny configurations shared by the flatbed tests."""

from __future__ import annotations

import dataclasses

from matforge.methods.flatbed.config import NetworkConfig, TrainConfig, preset

#: Tiny sizes so that the whole suite runs in about a minute on two shared cores.
DATA_SIZE, CROP = 48, 32


def tiny_config(stage: str = "estimator", **changes) -> TrainConfig:
    """The small preset at 32 px crops of 48 px materials, batch 2, 3 steps, no dropout (deterministic); the
    estimator stage on the simulated diffuse scans, so it trains alone (tests of ``"delit"`` say so)."""
    cfg = preset("small", stage, steps=3, log_every=1, albedo_input="simulated")
    cfg = cfg.replace(network=dataclasses.replace(cfg.network, dropout=0.0),
                      augment=dataclasses.replace(cfg.augment, crop=CROP, cutmix_warmup=0),
                      data=dataclasses.replace(cfg.data, materials=4, size=DATA_SIZE, shard_size=3))
    return cfg.replace(**changes)


def tiny_network(**changes) -> NetworkConfig:
    return dataclasses.replace(tiny_config().network, **changes)
