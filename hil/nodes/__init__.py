"""The bus nodes, each one deterministic cycle with no clock: the robot
(:mod:`~hil.nodes.robot`, a Panda behind the protocol, with its reflexes and watchdog), the
driver (:mod:`~hil.nodes.driver`, ``rtctl.Controller.step()`` on the bus) and the operator
(:mod:`~hil.nodes.operator`); the trials around an arm (:mod:`~hil.nodes.session`, on its
:class:`~hil.nodes.session.Arm` protocol) and their record (:mod:`~hil.nodes.trial`); the
cycle timers (:mod:`~hil.nodes.latency`) and the options every node process shares
(:mod:`~hil.nodes.cli`).

The processes around them (``python -m hil.robot|driver|operator``) are :mod:`hil.robot`,
:mod:`hil.driver` and :mod:`hil.operator`; the runners are :mod:`hil.run`. Nothing here
imports either.
"""
