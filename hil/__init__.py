"""The robot world: a simulated Panda (PyBullet) behind a CAN bus, the MMC controller that made
the training data, the data generator, and the simulated operator.

Imports pybullet, python-can and cantools; may import :mod:`rtctl`, never the reverse.
"""
