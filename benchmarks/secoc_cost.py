"""What the authenticated bus mode (hil/bus/secoc.py) costs: per frame, on the bus, per round.

    python -m benchmarks.secoc_cost --out results/hil/secoc_cost.json

* ``mac_us``: sealing and opening one JointCommand (``--reps`` times each, fresh frames),
  p50 / p99 [us].
* ``bus_load``: the worst-case share of a 1 / 5 Mbit/s CAN FD bus at 250 Hz, plain and secured
  (:func:`hil.bus.protocol.bus_load` with :data:`hil.bus.secoc.SECURED_LENGTHS`).
* ``round``: a lockstep teleop round (seed 5, 4 trials of at most 2.5 s), plain and
  authenticated, in alternation ``--rounds`` times each: wall time per cycle, and whether the
  trials are identical (they must be: the mode changes frames, never motion).
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import asdict

import numpy as np

from benchmarks._machine import machine, save_json


def _pct(a: list[float]) -> dict:
    x = np.array(a)
    return {
        "p50_us": round(float(np.percentile(x, 50)), 2),
        "p99_us": round(float(np.percentile(x, 99)), 2),
    }


def mac_cost(reps: int) -> dict:
    from hil.bus import protocol as P
    from hil.bus import secoc as S

    key = S.Key(bytes(range(32)))
    tx, rx = S.Authenticator(key), S.Authenticator(key)
    plain = P.encode_command(np.full(7, 0.01), 0)
    seal, open_ = [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        data = tx.seal(P.COMMAND, plain)
        t1 = time.perf_counter()
        assert rx.open(P.COMMAND, data)[1] is None
        t2 = time.perf_counter()
        seal.append((t1 - t0) * 1e6)
        open_.append((t2 - t1) * 1e6)
    return {"seal": _pct(seal), "open": _pct(open_)}


def rounds(n: int) -> dict:
    from hil.run import run
    from hil.run.config import RunConfig

    os.environ.setdefault("RTCTL_BENCH_KEY", bytes(range(40, 72)).hex())
    per_cycle: dict[str, list[float]] = {"plain": [], "authenticated": []}
    trials: dict[str, list] = {}
    for _ in range(n):
        for name, key in (("plain", None), ("authenticated", "env:RTCTL_BENCH_KEY")):
            cfg = RunConfig(mode="teleop", model=None, seed=5, max_trial_s=2.5, auth_key=key)
            t0 = time.perf_counter()
            rep = run(cfg)
            per_cycle[name].append((time.perf_counter() - t0) / rep.cycles * 1e6)
            trials[name] = [asdict(t) for t in rep.trials]
    plain, auth = np.median(per_cycle["plain"]), np.median(per_cycle["authenticated"])
    return {
        "wall_us_per_cycle_median": {
            "plain": round(float(plain), 1),
            "authenticated": round(float(auth), 1),
        },
        "ratio": round(float(auth / plain), 3),
        "trials_identical": trials["plain"] == trials["authenticated"],
        "rounds_each": n,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--reps", type=int, default=20000, help="frames sealed and opened")
    ap.add_argument("--rounds", type=int, default=3, help="lockstep rounds per mode")
    ap.add_argument("--out", default="results/hil/secoc_cost.json")
    args = ap.parse_args(argv)
    from hil.bus import protocol as P
    from hil.bus import secoc as S

    traffic = P.default_traffic(250.0)
    result = {
        "machine": machine(),
        "mac_us": mac_cost(args.reps),
        "bus_load_250hz": {
            "plain": round(P.bus_load(traffic), 4),
            "secured": round(P.bus_load(traffic, lengths=S.SECURED_LENGTHS), 4),
        },
        "round": rounds(args.rounds),
    }
    save_json(result, args.out)
    m, b, r = result["mac_us"], result["bus_load_250hz"], result["round"]
    print(
        f"seal p50 {m['seal']['p50_us']} us, open p50 {m['open']['p50_us']} us; bus load "
        f"{100 * b['plain']:.1f} % -> {100 * b['secured']:.1f} %; lockstep round "
        f"{r['ratio']:.3f}x wall per cycle, trials identical: {r['trials_identical']}"
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
