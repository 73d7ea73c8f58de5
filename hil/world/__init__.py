"""The world: the PyBullet Panda and its table (:mod:`~hil.world.panda`), the MMC reactive
controller that drives the training data's reaching motions (:mod:`~hil.world.mmc`) and the
scenes, as data (:mod:`~hil.world.scenes`: the benchmark's tables, scene files, the seeded
scene families).

Depends on PyBullet, Pinocchio, the QP solvers and :mod:`rtctl`; nothing here knows the bus.
"""
