"""A live view of a HIL run in the browser, served from this machine (issue 18).

:class:`~hil.view.live.LiveView` serves a page (``static/``: plain HTML, JavaScript and canvas,
nothing loaded from elsewhere) that draws the arm from above (x-y) and from the side (x-z): its
links, the cubes, the grasp point's past path, the predicted trajectory with its 1-sigma
spread, a bar per cube for the goal belief, and the paper's Fig. 7 quantities as rolling plots
over the trial (goal belief, blend weights w_g, w_g', w_tr, w_tr'), with the mode, the status,
the operator's instruction and the keys held. The page's keys (the paper's six: arrows, ``a``,
``z``; Space stops) come back as key-down/up events to ``on_key``.

One concept a module: ``snapshot`` (what the control thread copies), ``frames`` (a snapshot
into a frame: kinematics, path, spread, JSON; the view's thread), ``server`` (HTTP, Server-Sent
Events, key events), ``live`` (:class:`LiveView`, which ties them and keeps the control loop
free of all of it).

    python -m hil.run ... --view         # HUMAN's runner; see the README, "Live view"
"""

from hil.view.live import LiveView, ViewError

__all__ = ["LiveView", "ViewError"]
