"""Shared-autonomy study (the paper's Table II) with simulated operators.

    rtctl study shared-autonomy [--operators 10] [--rounds 3] [--seed 0] [--quick]

Protocol (docs/sources.md#experiments; every choice below is also written into
``study_shared_autonomy.json``):

1. **Participants.** Operator ``i`` (``i = 0 .. --operators - 1``) has the seed ``--seed + i``:
   its parameters are ``hil.person.operator.OperatorConfig.draw(default_rng([seed, 1]))`` (what
   ``hil.run.run(seed=seed)`` draws by itself) and every one of its runs uses the run seed
   ``seed``, so the four methods see the same first-round cube order (common random numbers;
   the operator's noise draws diverge as soon as the robot moves differently).
2. **Methods**, in an order drawn per operator from ``default_rng([seed, 2])`` (recorded; the
   simulated operator neither learns nor tires, so the order cannot change its numbers):
   ``teleop``; ``maxent-frozen`` (the MaxEnt-IOC baseline as the authors released it, whose
   predictor state never leaves the start pose, ``MaxEntConfig(frozen_state=True)``: the row the
   paper ran); ``maxent`` (state-updating, ``MaxEntConfig()``); ``rt`` (Robot Trajectron with the
   exported ``--model``, the controller's defaults). Optionally ``rt-tuned`` (``--rt-assist``):
   RT with other :class:`rtctl.assist.AssistConfig` values, to be chosen on the tuning operators
   (seeds ``TUNE_SEED0 ..``), never on the reported ones. The search this study's author ran
   there (``results/studies/shared_autonomy_tuning_log.json``) found no setting better than the
   defaults, so none is run by default.
3. **Runs.** ``hil.run.run(mode, rounds=--rounds, seed)``: the lockstep HIL harness (operator
   tick 0.1 s, controller and robot at 250 Hz over the virtual CAN bus). A round is 4 trials (all
   4 cubes of ``rtctl.config.PAPER_CUBES``, seeded order), each from home.
4. **Metrics** (§3.1, §5.6): ``time_s`` = per-trial time from the first press to the grasp
   trigger [s]; ``inputs`` = per-trial operator ticks (0.1 s) with a button held; ``path_m`` =
   per-round sum over the 4 trials of the grasp point's path length [m]; also the success rate
   (the intended cube triggered), press events per trial (rising edges of the six buttons) and
   path / straight-line distance. Every trial counts, failed ones included. Per operator the
   mean over its trials (rounds for ``path_m``), then mean and sample sd (ddof 1) across
   operators, as the paper reports.
5. **Tests**, RT vs each baseline, paired across operators on the per-operator means: an exact
   two-sided sign-flip permutation test (all ``2^n`` sign patterns of the differences for
   ``n <= 16``; a seeded Monte-Carlo of ``2^16`` patterns above) and the paired t statistic
   (numpy; its two-sided p from ``scipy.stats.t`` when scipy is importable, else ``None``).
6. **Calibration check.** The operator model was calibrated (teleop path / straight ≈ 1.35, the
   paper's teleop row) on operators with seeds ``CAL_SEED0 ..``, disjoint from the reported
   ones; the study re-measures teleop on them with the calibrated draw and with
   ``OperatorConfig.draw_uncalibrated`` (the model before calibration).
7. **Goal** (stated per metric): RT reduces the metric by >= 20 % against teleop and its mean
   is below both MaxEnt variants' means.

Outputs under ``--out``: ``study_shared_autonomy.json`` (everything), ``.md`` (the table beside
the paper's) and ``.png`` (a Table II bar chart).
"""

from __future__ import annotations
