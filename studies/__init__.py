"""Reproductions of the paper's experiments, one package per study, each run by ``rtctl study
NAME`` (or ``python -m studies.NAME``, the same options).

* ``accuracy``: Table I, prediction accuracy (RT, baselines) on our test split and the
  authors'-generator reference set;
* ``shared_autonomy``: Table II, teleop vs MaxEnt IOC vs RT through the HIL harness;
* ``intent``: Fig. 8(b), change-of-intent accuracy under position noise.

Each study's package holds ``settings`` (its fixed choices and the paper's numbers), the runs
(``run`` / ``recording``: the study's HIL calls, or ``evaluation`` for accuracy), the analysis
(``analysis``, ``estimators``, ``evaluation``), ``report`` (Markdown, figure) and ``cli``
(``build_parser()`` and ``main(argv) -> int``). Shared by the studies: :mod:`studies.stats`
(paired tests, bootstrap intervals), :mod:`studies.logs` (measurement logs kept under
``results/``) and :mod:`studies._report` (provenance, writing the files).

Each writes, under ``--out`` (default ``results/``), ``study_NAME.json`` (numbers, the paper's
numbers, the exact command, seeds, model hash, wall time), ``study_NAME.md`` (the table) and its
figures. This package may import ``rtctl``, ``export`` (torch) and ``hil`` (pybullet); nothing
imports it.
"""
