"""The simulated person: the six-button operator's policy (:mod:`~hil.person.operator`), the
continuous hand of a joystick or SpaceMouse (:mod:`~hil.person.twist`) and the operator styles
of the benchmark and the operator data (:mod:`~hil.person.styles`).

NumPy and :mod:`rtctl`'s facts only: a person sees the grasp point and holds an input; putting
it on the bus is :mod:`hil.nodes.operator`'s job.
"""
