"""The street world: agents posed at an instant."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pipeline.synth.presets import get_preset
from pipeline.synth.render import drive_setup


def test_still_agents_are_posed_once_and_the_cache_changes_nothing():
    setup = drive_setup(0, 0, get_preset("tiny"), 1.65)
    world = setup.world
    centre = setup.poses[3][:2, 3]
    first = {p.agent.index: p for p in world.agents_at(0.3, centre, 500.0)}
    later = {p.agent.index: p for p in world.agents_at(0.8, centre, 500.0)}
    still = [i for i in first.keys() & later.keys() if first[i].agent.speed == 0 and first[i].agent.follow is None]
    moving = [i for i in first.keys() & later.keys() if first[i].agent.speed != 0]
    assert still and moving
    assert all(first[i] is later[i] for i in still)
    assert all(np.linalg.norm(first[i].t - later[i].t) > 0.1 for i in moving)  # at least 0.2 m/s for 0.5 s
    fresh = {p.agent.index: p for p in replace(world, _still={}).agents_at(0.8, centre, 500.0)}
    assert fresh.keys() == later.keys()
    for i in fresh:
        np.testing.assert_array_equal(fresh[i].mesh.vertices, later[i].mesh.vertices)
        np.testing.assert_array_equal(fresh[i].t, later[i].t)
