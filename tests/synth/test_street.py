"""Every valid setting plans a street: a sweep over seeds x durations x illuminations of the street planning and
textures only (no rendering, no events), at coarse texels so that the whole sweep stays cheap."""

from __future__ import annotations

import numpy as np
import pytest

from dsecmod.synth.generate import ILLUMINATIONS, SynthConfig, plan_street

SEEDS = range(41)
SECONDS = (1.0, 4.0, 10.0, 30.0)


@pytest.mark.parametrize("illumination", sorted(ILLUMINATIONS))
@pytest.mark.parametrize("seconds", SECONDS)
def test_every_seed_plans_a_street(seconds: float, illumination: str) -> None:
    for seed in SEEDS:
        config = SynthConfig(seconds=seconds, seed=seed, illumination=illumination)
        ego, ground, facades, sky, users = plan_street(np.random.default_rng(seed), config, coarseness=10.0)
        for texture in (ground, *facades, sky, *(t for _, t in users)):
            assert texture.albedo.size > 0 and np.isfinite(texture.albedo).all(), (seed, seconds, illumination)
        assert users and ego.max_z > 0
