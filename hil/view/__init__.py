"""A live view of a HIL run in the browser, served from this machine.

:class:`~hil.view.live.LiveView` serves a page (``static/``: plain HTML, JavaScript and canvas,
nothing loaded from elsewhere) that draws the arm from above (x-y) and from the side (x-z): its
links, the cubes, the grasp point's past path, the predicted trajectory with its 1-sigma
spread, a bar per cube for the goal belief, and the paper's Fig. 7 quantities as rolling plots
over the trial (goal belief, blend weights w_g, w_g', w_tr, w_tr'), with the mode, the status,
the operator's instruction and the keys held. The page's keys (the paper's six: arrows, ``a``,
``z``; Space stops, ``q`` quits) come back as key-down/up events to ``on_key``.

One concept a module: ``snapshot`` (what the control thread takes, packed for the view's
process), ``frames`` (a snapshot into a frame: kinematics, path, spread, JSON), ``server``
(HTTP, Server-Sent Events, key events), ``worker`` (the view's own process: the server and the
frames, fed over a socket), ``live`` (:class:`LiveView`: starts the process, offers it
snapshots without ever waiting, hands the page's keys to ``on_key``).

    python -m hil.run --operator human --input browser --view    # README, "Live view"
"""

from hil.view.live import LiveView, ViewError

__all__ = ["LiveView", "ViewError"]
