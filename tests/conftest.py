"""Shared fixtures: seeded generators and the developers' data folders (skipped when absent)."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from mdot_live.core.paths import shared_beat_dataset, shared_dance_dataset

torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory, monkeypatch):
    """Caches go to a temporary folder, never to the user's home or beside the data."""
    monkeypatch.setenv("MDOT_CACHE", str(tmp_path_factory.mktemp("cache")))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


@pytest.fixture(scope="session")
def dance_dataset():
    path = shared_dance_dataset()
    if path is None:
        pytest.skip("the Tang et al. dance dataset is not present (../shared/dance_dataset)")
    return path


@pytest.fixture(scope="session")
def beat_dataset():
    path = shared_beat_dataset()
    if path is None:
        pytest.skip("the beat dataset is not present (../shared/beat_dataset)")
    return path
