"""Running the HIL: what a run is asked to do (:class:`RunConfig`), the trial loop every
runner drives (:mod:`hil.run.loop`), the runners (the lockstep :func:`run`, the kinematic
:mod:`hil.run.kinematic`, the three processes :mod:`hil.run.processes`) and what a run reports
(:class:`RunReport`). ``python -m hil.run`` is :func:`hil.run.cli.main`.
"""

from hil.run.config import RunConfig
from hil.run.lockstep import run
from hil.run.report import RunReport

__all__ = ["RunConfig", "RunReport", "run"]
