"""The offline side's producer: training data in the dataset format of :mod:`rtctl.data`.

* :mod:`~datagen.reaching`: Traj100k-style reaching motions, the MMC controller driving the
  PyBullet Panda to random targets with noise (``rtctl generate``);
* :mod:`~datagen.operators`: the simulated operators' styles driving the controller on the
  kinematic runner (``rtctl generate --source operators``);
* :mod:`~datagen.shards`: the shard directory both write (manifest, resume, checks), run by a
  process pool or as Ray tasks (:mod:`~datagen.raypool`).

Imports :mod:`hil` and :mod:`rtctl`; :mod:`export` (training) reads what it writes through
:mod:`rtctl.data`, never by importing it.
"""
