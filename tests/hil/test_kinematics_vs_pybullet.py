"""Pinocchio on example-robot-data's URDF against PyBullet's own panda.urdf."""

import numpy as np
import pytest

pybullet = pytest.importorskip("pybullet")

from hil.world.panda import GRASP_LINK, PandaWorld  # noqa: E402
from rtctl.limits import PANDA  # noqa: E402


def test_grasp_frame_matches_pybullet_grasptarget(kin):
    rng = np.random.default_rng(7)
    qs = rng.uniform(PANDA.joint.q_min, PANDA.joint.q_max, size=(1000, 7))
    with PandaWorld() as world:
        name = world.p.getJointInfo(world.robot, GRASP_LINK)[12].decode()
        assert name == "panda_grasptarget"
        worst_p, worst_r = 0.0, 0.0
        for q in qs:
            world.reset_arm(q)
            pb = world.grasp_pose_matrix()
            pose = kin.ee_pose(q)
            worst_p = max(worst_p, float(np.abs(pose.position - pb.position).max()))
            dR = pose.rotation.T @ pb.rotation
            angle = np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1))
            worst_r = max(worst_r, float(angle))
    assert worst_p <= 1e-6, worst_p
    assert worst_r <= 1e-6, worst_r
