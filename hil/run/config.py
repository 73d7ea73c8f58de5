"""What a HIL run is asked to do: :class:`RunConfig`, one frozen, validated value that both
runners take (the lockstep :func:`hil.run.run` and the separate processes of
:func:`hil.run.processes.run_processes`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from hil.bus.faults import FaultConfig
from hil.bus.transport import INTERFACES
from hil.human.config import HumanConfig
from hil.person.operator import OperatorConfig
from rtctl.config import MODES, PAPER_CUBES, ControllerConfig
from rtctl.errors import ConfigError
from rtctl.obstacles import Box, check_boxes

#: ``RunConfig.belief`` values: the mode's own belief, or a benchmark bound.
BELIEFS = ("own", "oracle", "uniform", "cv", "nomodel", "oracle-cv")
#: ControllerConfig fields a RunConfig sets itself (``controller`` may not override them).
_OWN = {
    "rate_hz": "rate_hz", "mode": "mode", "model": "model", "goals": "cubes",
    "obstacles": "obstacles",
}  # fmt: skip


def _fail(name: str, value: Any, expected: str) -> ConfigError:
    return ConfigError(f"RunConfig.{name}={value!r}; expected {expected}")


@dataclass(frozen=True)
class RunConfig:
    """One HIL run: ``rounds`` rounds, one trial per cube each (``hil.nodes.session``).

    Attributes:
        mode: the controller's mode, ``"rt"``, ``"maxent"`` or ``"teleop"``.
        model: the exported ``.onnx`` model (mode ``"rt"`` only; ignored otherwise).
        rounds: rounds of trials (>= 1).
        seed: the run's seed (>= 0): the operator's goal order and presses and, unless
            ``operator`` is given, the operator itself (``OperatorConfig.draw`` of
            ``default_rng([seed, 1])``); the fault injection.
        rate_hz: control and state rate [Hz]; ``rate_hz * 0.1 s`` a whole number of cycles.
        max_trial_s: a trial ends unfinished after this long [s] (bus time).
        max_wall_s: end the session after this long [s] of wall-clock time (the unfinished trial
            is dropped; for soaks); ``None``: run every round.
        interface: the bus, ``"virtual"`` (python-can's in-process bus; lockstep only),
            ``"local"`` (:mod:`hil.bus.localbus`) or ``"socketcan"``.
        channel: the bus channel (``None``: a fresh one; socketcan needs one, e.g. ``vcan0``).
        operator: the simulated participant (:class:`hil.person.operator.OperatorConfig`); ``None``:
            drawn from ``seed``.
        faults: a fault spec injected into the driver's commands (:meth:`FaultConfig.parse`,
            e.g. ``"drop=0.05,delay=2ms"``), or ``None``.
        log: write every frame on the bus to this python-can log (``.log``, ``.asc``, ``.blf``).
        realtime: pace the lockstep loop by the monotonic clock and count deadline misses
            (the separate processes are always paced).
        spin_us: with pacing, busy-wait this long [us] before each deadline.
        catch_up: with pacing, run a cycle for every deadline that passed during an overrun,
            back to back, instead of dropping them (:class:`hil.run.pacing.Pacer`'s
            ``skip_missed``).
        rt_priority: ``SCHED_FIFO`` priority 1..99 of the paced loop (0: off).
        robot_cpu: with separate processes (:func:`hil.run.processes.run_processes`), pin the
            robot's process to this CPU and the other nodes (the driver, its prediction child,
            the operator) to the rest, so that nothing else runs on the robot's core: the
            in-VM stand-in for a core of its own (``None``: no pinning; the lockstep loop is
            one process and refuses it).
        freeze_gc: with ``realtime``, freeze the garbage collector after set-up and at each
            trial start.
        switch: the operator changes its mind once per trial, to another cube on the table.
        record_paths: each trial also carries the operator's ticks (``path``, ``buttons``).
        controller: :class:`rtctl.ControllerConfig` fields to override, by name (e.g.
            ``{"maxent": MaxEntConfig(frozen_state=True)}``; ``None``: none); ``rate_hz``,
            ``mode``, ``model`` and ``goals`` come from this config.
        cubes: the scene's cube centres ``(x, y, z)`` [m], base frame (1 to 8 cubes).
        obstacles: the scene's boxes (:class:`rtctl.obstacles.Box`, or their scene-file form),
            checked by :func:`rtctl.obstacles.check_boxes`; each trial books the arm's contacts
            with them (``Trial.contacts``). Default: none, an open table.
        belief: ``"own"`` (the mode's belief), or a benchmark bound that replaces the goal
            probabilities the mode's law sees (lockstep only): ``"oracle"`` (the cube the
            operator is reaching for, certain; :class:`hil.run.bounds.OracleBelief`) or
            ``"uniform"`` (every cube equally likely; :class:`hil.run.bounds.UniformBelief`);
            in mode ``"rt"`` the no-model bounds ``"cv"`` (the mode's belief, its learned
            trajectory replaced by constant velocity: :class:`hil.run.bounds.ConstantVelocityPath`)
            and ``"nomodel"`` (no ONNX loaded: the motion-only filter and a constant-velocity
            path), and ``"oracle-cv"`` (both: the cube reached for, certain, and a
            constant-velocity path; what the learned path adds once the goal is known).
        auth_key: authenticated frames (:mod:`hil.bus.secoc`) under the key of this source: a
            file, or ``"env:NAME"`` (``"env"``: ``RTCTL_CAN_KEY``); the source, never the
            key, so a config can be printed and recorded. ``None``: the plain protocol.
    """

    mode: str = "rt"
    model: str | None = "rt-operators"
    rounds: int = 1
    seed: int = 0
    rate_hz: float = 250.0
    max_trial_s: float = 40.0
    max_wall_s: float | None = None
    interface: str = "virtual"
    channel: str | None = None
    operator: OperatorConfig | None = None
    faults: str | None = None
    log: str | None = None
    realtime: bool = False
    spin_us: float = 500.0
    catch_up: bool = False
    rt_priority: int = 0
    robot_cpu: int | None = None
    freeze_gc: bool = True
    switch: bool = False
    record_paths: bool = False
    controller: Mapping[str, Any] | None = field(default_factory=dict)
    cubes: tuple[tuple[float, float, float], ...] = PAPER_CUBES
    obstacles: tuple[Box, ...] = ()
    belief: str = "own"
    auth_key: str | None = None
    human: HumanConfig | None = None

    def __post_init__(self) -> None:
        from rtctl.features import steps_per_tick

        if self.mode not in MODES:
            raise _fail("mode", self.mode, f"one of {', '.join(MODES)}")
        if self.mode == "rt" and not self.model:
            raise _fail("model", self.model, "an exported .onnx model for mode 'rt'")
        for name in ("rounds", "seed", "rt_priority"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer):
                raise _fail(name, v, "an integer")
        if self.rounds < 1:
            raise _fail("rounds", self.rounds, "at least 1")
        if self.seed < 0:
            raise _fail("seed", self.seed, "a seed >= 0")
        if not 0 <= self.rt_priority <= 99:
            raise _fail("rt_priority", self.rt_priority, "0 (off) or a priority 1..99")
        cpu = self.robot_cpu
        if cpu is not None and (isinstance(cpu, bool) or not isinstance(cpu, int) or cpu < 0):
            raise _fail("robot_cpu", cpu, "a CPU number >= 0 or None")
        self._positive("rate_hz", self.rate_hz)
        try:
            steps_per_tick(self.rate_hz)
        except ConfigError:
            raise _fail("rate_hz", self.rate_hz, "rate_hz * 0.1 s a whole number") from None
        self._positive("max_trial_s", self.max_trial_s)
        if self.max_trial_s * self.rate_hz < 1:
            raise _fail("max_trial_s", self.max_trial_s, "at least one control cycle")
        if self.max_wall_s is not None:
            self._positive("max_wall_s", self.max_wall_s)
        if not (math.isfinite(self.spin_us) and self.spin_us >= 0):
            raise _fail("spin_us", self.spin_us, "a time >= 0 [us]")
        if self.interface not in INTERFACES:
            raise _fail("interface", self.interface, f"one of {', '.join(INTERFACES)}")
        if self.channel is not None and not isinstance(self.channel, str):
            raise _fail("channel", self.channel, "a channel name or None")
        for name in ("realtime", "catch_up", "freeze_gc", "switch", "record_paths"):
            if not isinstance(getattr(self, name), bool):
                raise _fail(name, getattr(self, name), "True or False")
        if self.auth_key is not None and not (isinstance(self.auth_key, str) and self.auth_key):
            raise _fail("auth_key", self.auth_key, "a key file or env:NAME, or None")
        if self.belief not in BELIEFS:
            raise _fail("belief", self.belief, f"one of {', '.join(BELIEFS)}")
        if self.belief != "own" and self.mode == "teleop":
            raise _fail("belief", self.belief, "'own' in mode 'teleop' (it has no belief)")
        if self.belief in ("cv", "nomodel", "oracle-cv") and self.mode != "rt":
            raise _fail("belief", self.belief, "a no-model bound of mode 'rt' (RT's trajectory)")
        self._check_operator()
        self._check_human()
        self._check_faults()
        self._check_controller()
        self._check_cubes()
        boxes = check_boxes(self.obstacles, "RunConfig.obstacles box")
        object.__setattr__(self, "obstacles", boxes)

    def _positive(self, name: str, v: Any) -> None:
        number = isinstance(v, int | float) and not isinstance(v, bool)
        if not number or not (math.isfinite(v) and v > 0):
            raise _fail(name, v, "a finite number > 0")

    def _check_operator(self) -> None:
        if self.operator is not None and not isinstance(self.operator, OperatorConfig):
            raise _fail("operator", self.operator, "an hil.person.operator.OperatorConfig or None")

    def _check_human(self) -> None:
        if self.human is None:
            return

        if not isinstance(self.human, HumanConfig):
            raise _fail("human", self.human, "an hil.human.config.HumanConfig or None")
        if self.operator is not None:
            raise _fail("operator", self.operator, "None with a person at the controls (human)")
        if not self.realtime:
            raise _fail("realtime", self.realtime, "True with a person at the controls (human)")

    def _check_faults(self) -> None:
        if self.faults is None:
            return
        if not isinstance(self.faults, str):
            raise _fail("faults", self.faults, "a fault spec like 'drop=0.05,delay=2ms' or None")

        try:
            FaultConfig.parse(self.faults, seed=self.seed)
        except ConfigError as e:
            raise ConfigError(f"RunConfig.faults={self.faults!r}: {e}") from None

    def _check_controller(self) -> None:
        if self.controller is None:  # as the old keyword's default: no overrides
            object.__setattr__(self, "controller", {})
        if not isinstance(self.controller, Mapping):
            raise _fail("controller", self.controller, "a mapping of ControllerConfig fields")
        known = {f.name for f in fields(ControllerConfig)}
        unknown = sorted(set(self.controller) - known)
        if unknown:
            raise _fail(
                "controller",
                dict(self.controller),
                f"ControllerConfig fields; unknown: {', '.join(unknown)}",
            )
        own = sorted(k for k in self.controller if k in _OWN)
        if own:
            instead = ", ".join(f"RunConfig.{_OWN[k]}" for k in own)
            raise _fail("controller", dict(self.controller), f"no {', '.join(own)} (set {instead})")
        object.__setattr__(self, "controller", dict(self.controller))

    def _check_cubes(self) -> None:
        try:
            c = np.asarray(self.cubes, dtype=float)
        except (TypeError, ValueError):
            raise _fail("cubes", self.cubes, "(x, y, z) cube centres [m]") from None
        if c.ndim != 2 or c.shape[1] != 3 or not 1 <= len(c) <= 8 or not np.isfinite(c).all():
            raise _fail("cubes", self.cubes, "1 to 8 finite (x, y, z) cube centres [m]")
        object.__setattr__(self, "cubes", tuple(tuple(float(v) for v in row) for row in c))

    # -- what the runners build from it -------------------------------------------------------
    def controller_config(self) -> ControllerConfig:
        """The driver's :class:`rtctl.ControllerConfig`: this run's rate, mode, model (mode
        ``"rt"``), cubes as goals and obstacles, with the ``controller`` overrides."""
        return ControllerConfig(
            rate_hz=self.rate_hz,
            mode=self.mode,
            model=self.model if self.mode == "rt" else None,
            goals=self.cubes,
            obstacles=self.obstacles,
            **(self.controller or {}),
        )

    def operator_config(self) -> OperatorConfig:
        """The participant: ``operator``, or the one ``seed`` draws; with ``switch`` and no
        ``switch_fraction`` of its own, it switches between 20 % and 80 % of the way."""
        op = self.operator or OperatorConfig.draw(np.random.default_rng([self.seed, 1]))
        if self.switch and op.switch_fraction is None:
            op = replace(op, switch_fraction=(0.2, 0.8))
        return op
