"""Change-of-intent study (the paper's Fig. 8(b)): robustness to position noise and adaptability.

    rtctl study intent [--trajectories 40] [--noise-seeds 20] [--seed 0] [--quick]
                       [--maxent-input {positions,buttons}]

Protocol (docs/sources.md#experiments; every choice below is also written into
``study_intent.json``):

1. **Recording.** The simulated six-button operator (``hil.person.operator``) drives the PyBullet
   Panda over the virtual CAN bus in teleop (``hil.run.run(mode="teleop", switch=True,
   record_paths=True)``, lockstep, one round per seed, seeds ``--seed``, ``--seed + 1``, ...).
   Each seed is one simulated participant (``OperatorConfig.draw``) whose switch fraction is the
   spec's U(0.3, 0.6) of the initial distance to goal A. A trial is kept when it switched from A to
   B, grasped B, and has at least ``MIN_ZONE_TICKS`` ticks before and after the switch. Paths are
   the grasp point [m, base frame] at every 0.1 s operator tick, stored rounded to 1 um (the
   replay uses the stored values).
2. **Replay** (open loop, 10 Hz, one estimate per tick). The goals are the cubes still on the
   table in that trial (``rtctl.config.PAPER_CUBES`` minus the ones grasped earlier in the
   round), in cube order, as the HIL run hands them to the controller.

   * ``rt``: ``rtctl.Predictor`` on the controller's history (the last ``HISTORY_KEPT`` = 10
     positions, reset after a ``history_reset_jump`` jump, at least ``MIN_HISTORY`` = 3), decoded
     with ``ControllerConfig.goal_modes`` and scored by ``rtctl.goals.goals_from_prediction`` with
     ``ControllerConfig().goal`` (the authors' grid map). Before the first prediction the
     belief is the controller's initial 0.01/G. Unlike the controller, which predicts every 2nd
     tick, the replay predicts at every tick.
   * ``maxent`` / ``maxent_frozen`` (the spec's protocol, §3.3): ``rtctl.intent.MaxEntPredictor``
     with ``MaxEntConfig()`` (state-updating) / ``MaxEntConfig(frozen_state=True)`` (the released
     code), reset at the first (noisy) position. Its input is derived from the same (noisy)
     positions RT sees, as the paper's position-only recordings force: at tick t,
     ``v_u = v_max unit(x_{t+1} - x_t)`` (``estimators.position_velocities``, v_max = 0.1 m/s) at
     ``x_t``; ``MaxEntPredictor.update`` applies the ×1.3 command gain itself (``u = 1.3 v_u``,
     spec §2.1), so it is not applied here. It updates, as the controller does on model ticks
     while the user presses, on every tick whose displacement is non-zero (with noise: every
     tick; without: not while the robot stands). The last replayed tick has no successor and
     gets no update (its belief is the previous tick's). The robustness replay therefore
     includes the first post-switch position ``x_s``, noisy like the others, as the successor
     of the last scored tick ``s - 1``; it is not scored, and RT (causal) never sees it.
   * ``maxent_buttons`` / ``maxent_frozen_buttons`` (reported beside, not the spec's): the same
     predictors fed the operator's recorded buttons, as the controller's maxent mode is: updated
     on every tick with a button held, ``v_u = user_velocity(buttons, v_max)`` at the (noisy)
     position. Noise reaches them only through the positions they are scored at.
   * ``--maxent-input`` (default ``positions``) picks the pair the paper's claims and the
     "beyond the paper" goal are judged against; both pairs are always reported.
   * ``rt_fused`` (our remedy, not in the paper): RT's per-tick goal scores fused over time by a
     recursive Bayesian update with exponential forgetting, ``estimators.fuse``; its forgetting
     factor is chosen on recordings from seeds ``--seed + TUNE_SEED_OFFSET``, ... (disjoint from
     the reported ones) by a criterion of RT + fusion alone (``evaluation.tuning_score``), so it
     does not depend on MaxEnt or on ``--maxent-input``.

3. **Scoring.** At each tick the estimate is the argmax goal; it is correct when that goal is the
   intended one (A before ``switch_tick``, B from it on) *and strictly* the most probable: a tie
   (two goals within a relative 1e-9 of the maximum, e.g. a uniform belief) counts as wrong. So
   ticks without an estimate yet (RT's first 2 ticks, MaxEnt before its first update, RT's
   grid map when no predicted mode crosses the table plane) count as wrong. Accuracy = correct
   ticks / all ticks of the zone, pooled over the trajectories (the paper's definition).
4. **Zones.** Robustness: the ticks before the switch, with i.i.d. U(-eps, eps) added to every
   coordinate of every replayed position (the same draws, scaled by eps, for every eps), for each
   eps in ``EPSILONS`` and each of ``--noise-seeds`` noise draws (the recorded buttons of
   ``maxent*_buttons`` unchanged). Mean and sd are over the noise draws; a 95% bootstrap interval
   over trajectories is given too.
   Adaptability: the ticks from the switch on, without noise.
"""
