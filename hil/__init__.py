"""The robot world: a simulated Panda (PyBullet) behind a CAN bus, the MMC controller that made
the training data, the data generator, and the simulated operator.

Imports pybullet, python-can and cantools; may import :mod:`rtctl`, never the reverse.

The hardware-in-the-loop harness, one concept a module:

* ``franka.dbc`` the bus contract; ``protocol`` its codecs, the frame constructor, the send
  periods (``CYCLE_MS``) and bus load; ``bus`` / ``localbus`` which bus; ``faults`` fault
  injection on a node's sends;
* the three nodes, each a class and its process ``main()`` (``python -m hil.<node>``):
  ``robot`` (the PyBullet Panda, ``world``), ``driver`` (``rtctl.Controller.step()``),
  ``operator`` (the simulated six-button participant); ``nodecli`` their shared options;
* ``session`` the trials around the robot (cubes, goal order, grasp trigger, books), ``trial``
  the trial record and summary;
* ``config`` (``RunConfig``) what a run is asked to do, ``report`` (``RunReport``) what it
  reports; ``run`` the lockstep runner and the ``python -m hil.run`` command line,
  ``processes`` the same run as three processes; ``pacing`` real-time pacing, ``latency``
  the streaming step-latency summary, ``figures`` the round figure.
"""
