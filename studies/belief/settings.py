"""The belief study's fixed choices: which trials are recorded for tuning and for evaluation
(disjoint seeds), the scoring rules and the filter's fitted variants."""

from __future__ import annotations

#: Evaluation operator seeds (the benchmark's reported seeds 0..); tuning uses TUNE_SEEDS only.
EVAL_SEEDS = tuple(range(10))
#: Tuning seeds: disjoint from every evaluation seed, from the operator calibration (1000..),
#: the RT tuning (2000..) and the style tuning (3000..) seeds.
TUNE_SEEDS = tuple(range(5000, 5008))
#: ``(scene, style, seeds, rounds)`` of the evaluation recordings: the six-button operator of
#: the paper's study on the paper's table and the cluttered one, 3 rounds each; three other
#: styles on the paper's table, half the seeds, one round each (the 15-minute budget).
EVAL_JOBS = (
    ("paper", "six_button", EVAL_SEEDS, 3),
    ("cluttered", "six_button", EVAL_SEEDS, 3),
    ("paper", "continuous", EVAL_SEEDS[:5], 1),
    ("paper", "noisy", EVAL_SEEDS[:5], 1),
    ("paper", "switch", EVAL_SEEDS[:5], 1),
)
#: Tuning recordings: every tuning seed on three tables (the random one is a table no
#: evaluation trial sees), the styles taken in turn by seed, one round each.
TUNE_STYLES = ("six_button", "continuous", "noisy", "switch")
TUNE_SCENES = ("paper", "cluttered", "random")
#: ``--quick``: a smoke run (one evaluation and one tuning operator, one round each).
QUICK_EVAL_JOBS = (("paper", "six_button", (0,), 1),)
QUICK_TUNE_JOBS = (("paper", "switch", (5001,), 1),)


def tune_jobs() -> tuple[tuple[str, str, tuple[int, ...], int], ...]:
    """The tuning recordings (:data:`TUNE_SCENES` x :data:`TUNE_SEEDS`, styles in turn)."""
    return tuple(
        (scene, TUNE_STYLES[i % len(TUNE_STYLES)], (seed,), 1)
        for i, seed in enumerate(TUNE_SEEDS)
        for scene in TUNE_SCENES
    )


#: Trials measured: at least this many cubes on the table (issue 15).
MIN_CUBES = 3
#: The early part of a trial where "confidently wrong" and the argmax accuracy are measured.
EARLY_FRACTION = 0.4
#: p_max at or above this on a wrong cube is confidently wrong.
CONFIDENT = 0.5
#: Parts of a trial the log score is reported in.
PARTS = 5
#: The log score's floor: log(max(p_true, LOG_FLOOR)) (RT's grid can score a cube exactly 0).
LOG_FLOOR = 1e-6
#: Reliability diagram bins over p_max in [0, 1].
RELIABILITY_BINS = 10
#: Relative tolerance under which two goal probabilities tie (a tie is a wrong argmax).
TIE_RTOL = 1e-9
#: Forgetting factors of RT + fusion tried on the tuning trials (the intent study's set).
LAMBDAS = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95)
#: The filter's variants: which parameters are fitted (the others fixed at these values).
#: Names are the study's; ``filter`` is the full model whose fit becomes the shipped default.
VARIANTS: dict[str, dict[str, object]] = {
    "filter": {"map": "grid", "fixed": {}},
    "filter_motion": {"map": None, "fixed": {"alpha": 0.0}},
    "filter_rt_only": {"map": "grid", "fixed": {"beta": 0.0, "beta_xy": 0.0}},
    "filter_analytic": {"map": "analytic", "fixed": {}},
    # a goal-aware model's own posterior as the RT evidence (BeliefFilterConfig(evidence=
    # "learned")); with a model that reads no goals its map is all zero (uniform)
    "filter_learned": {"map": "learned", "fixed": {}},
    "filter_learned_only": {"map": "learned", "fixed": {"beta": 0.0, "beta_xy": 0.0}},
    "filter_no_xy": {"map": "grid", "fixed": {"beta_xy": 0.0}},
    "filter_no_hazard": {"map": "grid", "fixed": {"hazard": 0.0}},
    "filter_no_repeat": {"map": "grid", "fixed": {"repeat": 1.0}},
}
#: The beliefs replayed, in report order, and their labels.
METHODS = (
    "rt",
    "rt_fusion",
    "maxent",
    "filter",
    "filter_motion",
    "filter_rt_only",
    "filter_analytic",
    "filter_no_xy",
    "filter_no_hazard",
    "filter_no_repeat",
)
LABELS = {
    "rt": "RT grid map (today's default; normalised scores)",
    "rt_fusion": "RT + goal fusion (fuse_step, lambda tuned)",
    "maxent": "MaxEnt IOC, state-updating (as the controller runs it)",
    "filter": "Bayes filter: RT grid map + motion (ours, shipped defaults)",
    "filter_motion": "Bayes filter: motion only (mode maxent)",
    "filter_rt_only": "Bayes filter: RT grid map only",
    "filter_analytic": "Bayes filter: RT analytic map + motion",
    "filter_no_xy": "Bayes filter: RT grid + 3-D cosine only",
    "filter_no_hazard": "Bayes filter: RT grid + motion, no hazard",
    "filter_no_repeat": "Bayes filter: RT grid + motion, held commands count in full",
}
#: The issue's targets.
TARGETS = {
    "confidently_wrong_max": 0.05,
    "accuracy_over_maxent": 0.10,
    "log_score": "better than MaxEnt's in every fifth",
}
