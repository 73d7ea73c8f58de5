"""Reproductions of the paper's experiments, one module per study, each run by ``rtctl study NAME``.

* ``accuracy``: Table I, prediction accuracy (RT, baselines) on our test split and the
  authors'-generator reference set;
* ``shared_autonomy``: Table II, teleop vs MaxEnt IOC vs RT through the HIL harness;
* ``intent``: Fig. 8(b), change-of-intent accuracy under position noise.

Each module has ``build_parser()`` and ``main(argv) -> int`` and writes, under ``--out``
(default ``results/``), ``study_NAME.json`` (numbers, the paper's numbers, the exact command,
seeds, model hash, wall time), ``study_NAME.md`` (the table) and its figures. This package may
import ``rtctl``, ``export`` (torch) and ``hil`` (pybullet); nothing imports it.
"""
