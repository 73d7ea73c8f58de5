"""A person at the controls: human operator input for the HIL harness, and its recording.

Beside the simulated operator (:mod:`hil.person.operator`), a human drives the arm over the same bus
frames: ``Buttons`` (six buttons, +-x, +-y, +-z) from a keyboard, or ``Twist`` [m/s] from a
gamepad or a SpaceMouse, every 0.1 s operator tick. One concept a module:

* ``keys``: the paper's keyboard layout and :class:`~hil.human.keys.KeyState`, the thread-safe
  key-down/up state (the browser page and the terminal reader both feed it);
* ``terminal``: keys from a terminal without a display (termios raw mode; the release rule);
* ``axes``: the dead band and the device-to-base-frame mapping the analogue devices share;
* ``gamepad``: a joystick through pygame's event queue (optional ``human`` extra);
* ``spacemouse``: a 3Dconnexion SpaceMouse through pyspacemouse (optional ``human`` extra);
* ``devices``: the input devices behind one interface, and their errors;
* ``config``: :class:`~hil.human.config.HumanConfig`, what a person's session asks for
  (``RunConfig.human``);
* ``node``: :class:`~hil.human.node.HumanOperatorNode`, the operator node a person drives;
* ``recorder``: the session in the operator-data format (:mod:`datagen.operators`'s shards);
* ``runner``: what :mod:`hil.run` does for a person (the node and recorder in the rig, the
  halt, the report's part) and the command's set-up around the run (device, live view, Ctrl-C).

Nothing is imported here: ``import hil.human`` does no work and needs no optional library.
"""
