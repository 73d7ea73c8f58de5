"""The bus: the CAN contract (``franka.dbc``) and its codecs (:mod:`~hil.bus.protocol`), the
authenticated mode (:mod:`~hil.bus.secoc`, ``franka_secoc.dbc``), the buses a run opens
(:mod:`~hil.bus.transport`: SocketCAN, python-can's virtual bus, the machine-local bus of
:mod:`~hil.bus.localbus`) and fault injection on a node's sends (:mod:`~hil.bus.faults`).

Depends on python-can, cantools and :mod:`rtctl` only: nothing here knows the world, the
person or PyBullet.
"""
