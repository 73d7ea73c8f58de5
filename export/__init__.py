"""The offline side: datasets, the Robot Trajectron model, training, evaluation, ONNX export.

May import :mod:`rtctl`; modules that need torch import it themselves, so the numpy-only ones
(:mod:`export.windows`, :mod:`export.baselines`) work without it.
"""
