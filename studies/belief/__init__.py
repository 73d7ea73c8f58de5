"""The goal-belief replay study (issue 15, "Belief on replayed trials"): record simulated teleop
trials once through the lockstep HIL harness, replay the identical inputs through every goal
belief (RT's grid map, RT + goal fusion, MaxEnt IOC, the recursive Bayes filter of
:mod:`rtctl.belief_filter`), calibrate the filter on tuning trials only, and measure on
evaluation trials how often each belief is confidently wrong early, its argmax accuracy, its
log score per fifth of the trial and its reliability.

``python -m studies.belief [--quick]`` (:mod:`studies.belief.cli`) writes
``results/studies/study_belief.{json,md}`` and ``results/studies/study_belief_reliability.png``.
"""
