"""Operator styles for the shared-autonomy benchmark: seeded parameter sets of
:mod:`hil.person.operator`.

Each style is a kind of user; :func:`style_config` gives the participant of an operator seed in
that style, an :class:`hil.person.operator.OperatorConfig`. Every style starts from the calibrated
six-button participant of the seed (``OperatorConfig.draw(default_rng([seed, 1]))``, as
``hil.run`` and the shared-autonomy study draw it: its dead band, perception noise, slips and
pauses) and changes what makes the style, with the style's own draws from
``default_rng([seed, 1, 1 + STYLES.index(style)])``, so the same seed is "the same person" in
every style and the styles' draws never overlap. Ranges are uniform, per participant.

==============  ===========================================================================
style           what it models (parameters, units)
==============  ===========================================================================
six_button      the calibrated six-button operator, exactly ``OperatorConfig.draw``
continuous      a joystick / SpaceMouse: a float twist [m/s] toward the aim point
                (``input="twist"``, a new decision every 0.1 s tick), top speed U(0.085, 0.115)
                m/s (the controller caps it at v_max = 0.1), slowing within U(0.05, 0.12) m,
                direction noise sd U(0.1, 0.3) correlated over U(0.3, 1.0) s
noisy           a noisily rational presser: Boltzmann policy over the 26 directions with
                beta U(2.5, 4) (the default operator's is 10), perception noise sd x U(1.5, 2.5)
laggy           Reddy et al. 2018's laggy pilot: repeats its last command with probability
                p_repeat U(0.75, 0.9) each 0.1 s tick
single_axis     one button at a time, the axis with the largest weighted error first (greedy,
                multi_prob = 0)
hesitant        stops before most new presses: with p_hesitate U(0.5, 0.9) it first releases
                everything for 2 to U{4..8} ticks (0.1 s each) and re-aims on a fresh look;
                pauses p_pause U(0.05, 0.1) per decision
switch          changes its mind once per trial, between 20 % and 80 % of the way, after a
                latency of lo..lo+2 ticks, lo U{2..4} (run with ``RunConfig(switch=True)``,
                which draws the new goal)
reddy_laggy     the field's laggy pilot (Reddy et al. 2018, Schaff and Walter 2020): the
                previous command repeated with probability 0.8 each tick
reddy_noisy     the field's noisy pilot: a uniformly random one of the 27 button states with
                probability 0.5 each tick, else its own decision
single_dof      Robot-TrajectronV3's single-DOF user: the button of the axis with the largest
                error, held 5 ticks
mode_switch     Robot-TrajectronV3's mode-switching user: x-y for 20 ticks, then z for 20,
                and so on, its decisions within the mode
==============  ===========================================================================

The last four follow the literature's definitions exactly (fixed parameters, on the seed's
participant), so results compare with it; the first seven are ours, drawn per participant.

The study ``python -m studies.styles`` tunes and reports them, on the tuning seeds from
:data:`TUNING_SEED` (disjoint from the reported seeds 0..999, the operator calibration seeds
1000.. and the RT tuning seeds 2000..).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from hil.person.operator import OperatorConfig
from hil.person.twist import TwistConfig
from rtctl.errors import ConfigError
from rtctl.vocab import OPERATOR_STYLES

#: The styles, in the benchmark's order: the operator data's style codes
#: (:data:`rtctl.vocab.OPERATOR_STYLES`, the one list of them).
STYLES: tuple[str, ...] = OPERATOR_STYLES
#: First tuning seed of the style study (``python -m studies.styles``).
TUNING_SEED = 3000


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _continuous(base: OperatorConfig, rng: np.random.Generator) -> OperatorConfig:
    hand = TwistConfig(
        speed=_u(rng, 0.085, 0.115),
        min_speed=0.01,
        slow_radius=_u(rng, 0.05, 0.12),
        noise=_u(rng, 0.1, 0.3),
        noise_tau_s=_u(rng, 0.3, 1.0),
    )
    return replace(base, input="twist", decide_every=(1, 1), twist=hand)


def _noisy(base: OperatorConfig, rng: np.random.Generator) -> OperatorConfig:
    k = _u(rng, 1.5, 2.5)
    return replace(base, policy="boltzmann", beta=_u(rng, 2.5, 4.0), sigma0=base.sigma0 * k)


def _laggy(base: OperatorConfig, rng: np.random.Generator) -> OperatorConfig:
    return replace(base, p_repeat=_u(rng, 0.75, 0.9))


def _single_axis(base: OperatorConfig, rng: np.random.Generator) -> OperatorConfig:
    return replace(base, policy="greedy", multi_prob=0.0)


def _hesitant(base: OperatorConfig, rng: np.random.Generator) -> OperatorConfig:
    hi = int(rng.integers(4, 9))
    return replace(
        base,
        p_hesitate=_u(rng, 0.5, 0.9),
        hesitate_ticks=(2, hi),
        p_pause=_u(rng, 0.05, 0.1),
    )


def _switch(base: OperatorConfig, rng: np.random.Generator) -> OperatorConfig:
    lo = int(rng.integers(2, 5))
    return replace(base, switch_fraction=(0.2, 0.8), switch_latency=(lo, lo + 2))


def _reddy_laggy(base: OperatorConfig, rng: np.random.Generator) -> OperatorConfig:
    return replace(base, p_repeat=0.8)


def _reddy_noisy(base: OperatorConfig, rng: np.random.Generator) -> OperatorConfig:
    return replace(base, p_random=0.5)


def _single_dof(base: OperatorConfig, rng: np.random.Generator) -> OperatorConfig:
    return replace(base, single_dof_ticks=5)


def _mode_switch(base: OperatorConfig, rng: np.random.Generator) -> OperatorConfig:
    return replace(base, mode_ticks=20)


_MAKE: dict[str, Callable[[OperatorConfig, np.random.Generator], OperatorConfig]] = {
    "continuous": _continuous,
    "noisy": _noisy,
    "laggy": _laggy,
    "single_axis": _single_axis,
    "hesitant": _hesitant,
    "switch": _switch,
    "reddy_laggy": _reddy_laggy,
    "reddy_noisy": _reddy_noisy,
    "single_dof": _single_dof,
    "mode_switch": _mode_switch,
}


def style_config(name: str, seed: int) -> OperatorConfig:
    """The participant of operator seed ``seed`` in style ``name`` (one of :data:`STYLES`;
    module doc). ``six_button`` is exactly ``OperatorConfig.draw(default_rng([seed, 1]))``.

    Raises:
        ConfigError: ``name`` is not a style.
    """
    if name not in STYLES:
        raise ConfigError(f"operator style {name!r}; expected one of {', '.join(STYLES)}")
    base = OperatorConfig.draw(np.random.default_rng([seed, 1]))
    if name == "six_button":
        return base
    return _MAKE[name](base, np.random.default_rng([seed, 1, 1 + STYLES.index(name)]))
