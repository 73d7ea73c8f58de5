"""hil.world.panda.PandaWorld: the HIL scene's fixed cubes."""

import numpy as np
import pytest

pytest.importorskip("pybullet")

from hil.world.panda import PARKED_AT, PandaWorld, WorldConfig  # noqa: E402

CUBES = np.array([[0.5, 0.1, 0.05], [0.6, -0.1, 0.05], [0.45, 0.0, 0.05]])


def test_a_new_round_reuses_the_cubes_taken_off_and_loads_nothing():
    with PandaWorld(WorldConfig(physics_dt=0.001)) as w:
        first = w.place_objects(CUBES)
        n_bodies = w.p.getNumBodies()
        w.remove_object(first[1])  # grasped: off the table, out of reach
        assert first[1] not in w.objects
        np.testing.assert_allclose(w.object_position(first[1]), PARKED_AT)
        moved = CUBES + [0.0, 0.05, 0.0]
        again = w.place_objects(moved)
        assert sorted(again) == sorted(first) and w.p.getNumBodies() == n_bodies
        for body, c in zip(again, moved, strict=True):
            np.testing.assert_allclose(w.object_position(body), c, atol=1e-12)
        # another size is another cube: loaded, the others parked
        bigger = w.place_objects(CUBES[:1], scale=1.5)
        assert bigger[0] not in first and w.p.getNumBodies() == n_bodies + 1
        for body in first:
            np.testing.assert_allclose(w.object_position(body), PARKED_AT)


def test_spawned_cubes_are_still_removed():
    with PandaWorld(WorldConfig(physics_dt=0.001, n_objects=2, settle_steps=20)) as w:
        w.spawn_objects(np.random.default_rng(0))
        n_bodies = w.p.getNumBodies()
        w.remove_object(w.objects[0])  # a loose cube would fall forever if parked
        assert w.p.getNumBodies() == n_bodies - 1
