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


def test_ego_stops_and_takes_an_s_bend() -> None:
    from dsecmod.synth.world import CURVE_YAW_DEG, EgoTrajectory, RoadUser, auto_manoeuvres

    ego = EgoTrajectory(np.random.default_rng(0), 10.0, (6.0, 12.0), "stop+curve")
    assert ego.stop_s is not None and ego.curve_z is not None
    still = (ego.t > ego.stop_s[0]) & (ego.t < ego.stop_s[1])
    assert still.any() and np.abs(ego.speed[still]).max() == 0.0
    assert CURVE_YAW_DEG - 2 < np.rad2deg(np.abs(ego.yaw).max()) < CURVE_YAW_DEG + 2
    during_stop = 0.5 * (ego.stop_s[0] + ego.stop_s[1])
    assert np.allclose(ego.position(during_stop), ego.position(during_stop + 0.5))  # nothing sways while it stands
    lead = RoadUser(1, "car", "back", 1.8, 1.5, 1.75, 0.0, 0.0, 0.0, 0.0, 11.0, True, follows_ego=20.0)
    assert lead.speed(during_stop, ego) < 0.1 < lead.speed(1.0, ego)  # the lead car stops with the ego: static
    assert [auto_manoeuvres(seed, 10.0) for seed in range(4)] == ["stop+curve", "curve", "stop", "straight"]
    assert auto_manoeuvres(0, 5.0) == "curve" and auto_manoeuvres(0, 1.2) == "straight"
