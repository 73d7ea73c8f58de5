"""``rtctl study accuracy``: the paper's Table I (prediction accuracy in Traj100k) beside ours.

Rows, all at the paper's protocol t = 8 (every 20-frame 10 Hz chunk, present index 8, 12 future
frames = 1.2 s), ADE/FDE in mm:

* RT most likely (the shipped model, ``--rt``);
* RT best-of-K modes (the paper-configuration K = 25 model, ``--rt-modes``): every latent class
  decoded with mean feedback, the best one kept; this is what the authors' code reports as
  "Best-of-20" (docs/sources.md#metrics);
* RT best-of-N samples (``--rt``): z ~ p(z|x) and Gaussian feedback noise, seeded;
* the residual LSTM (``--lstm``), most likely (it is deterministic);
* constant velocity and zero velocity.

Each is evaluated on the 10 % test split of ``--data`` and on every trajectory of
``--reference`` (made by the authors' generator). The metrics come from
:mod:`export.evaluate` unchanged, so the numbers equal those of ``rtctl evaluate`` for the same
models, data, samples and seed. Writes ``OUT/study_accuracy.json`` and
``OUT/study_accuracy.md`` via :mod:`studies._report` (and ``OUT/study_accuracy.png``).
"""
