"""The robot world: a simulated Panda (PyBullet) behind a CAN bus, a simulated operator, and the
runs that put ``rtctl.Controller.step()`` between them. May import :mod:`rtctl`, never the
reverse. One concept a sub-package, each importing only those above it in this list:

* :mod:`hil.bus`: the CAN contract and codecs, the authenticated mode, the transports, faults;
* :mod:`hil.world`: the PyBullet Panda, the MMC controller, the scenes (data);
* :mod:`hil.person`: the simulated operator's policies and styles (NumPy only);
* :mod:`hil.nodes`: the robot, driver and operator nodes, the trial session and its books;
* :mod:`hil.human` (a person at the controls), :mod:`hil.view` (the live browser view);
* :mod:`hil.run`: the run's config and report, the one trial loop, the lockstep, kinematic and
  process runners, ``python -m hil.run``;
* the node processes, ``python -m hil.robot|driver|operator``: :mod:`hil.robot`,
  :mod:`hil.driver`, :mod:`hil.operator`.

The layers and one HIL cycle: docs/architecture.md (generated from the import graph).
"""
