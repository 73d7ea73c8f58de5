"""The operator styles' tuning study: teleop lockstep runs of every style of
:mod:`hil.person.styles` on the tuning seeds (:data:`hil.person.styles.TUNING_SEED` on),
their success rate, time, inputs and path / straight per style, written to
``results/data/operator_styles.json`` (``python -m studies.styles --help``).
"""
