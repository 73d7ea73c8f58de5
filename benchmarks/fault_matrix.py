"""The fault-injection matrix: every ``--faults`` class at several trial lengths, plain and
authenticated, with what should survive and what should end in a latched safe stop.

    python -m benchmarks.fault_matrix --out results/hil/fault_matrix.json

Each cell is a lockstep teleop round (seed 1, the paper's four cubes, the robot at 250 Hz) under
one fault spec and one trial length: ``full`` (40 s, every trial runs to its grasp) and short
time-outs of 2.0, 2.3 and 2.9 s (500, 575 and 725 cycles: several lengths mod 256, where a
counter window would show). A survivable fault must leave every full trial successful and every
trial ending ``ENABLED`` with no reflex; ``silence=1s@0.5s`` must trip the watchdog
(``COMM_FAULT``, latched for the trial, the next trial homed and enabled again) and
``estop=0.5s`` must latch ``ESTOP`` for the rest of the round (never released). With
``--auth`` each cell also runs in the authenticated mode (``hil.bus.secoc``) and records whether
its trials equal the plain run's (bar the error flag that names the refusal).
"""

from __future__ import annotations

import argparse
import os
import time

from benchmarks._machine import machine, save_json

SURVIVABLE = (
    "drop=0.2",
    "delay=2ms",
    "delay=8ms",
    "duplicate=0.1",
    "reorder=0.1",
    "corrupt=0.1",
    "bad_id=0.1",
    "bad_length=0.1",
    "drop=0.05,delay=2ms,corrupt=0.01,duplicate=0.01,reorder=0.01",
)
SAFE_STOP = {"silence=1s@0.5s": "COMM_FAULT", "estop=0.5s": "ESTOP"}
LENGTHS = {"full": 40.0, "2.0s": 2.0, "2.3s": 2.3, "2.9s": 2.9}
_KEY_ENV = "RTCTL_FAULT_MATRIX_KEY"


def cell(spec: str, max_trial_s: float, auth: bool) -> dict:
    from hil.run import run
    from hil.run.config import RunConfig

    cfg = RunConfig(
        mode="teleop",
        model=None,
        seed=1,
        faults=spec,
        max_trial_s=max_trial_s,
        auth_key=f"env:{_KEY_ENV}" if auth else None,
    )
    r = run(cfg).to_dict()
    trials = r["trials"]
    return {
        "trials": len(trials),
        "success": sum(t["success"] for t in trials),
        "end_modes": [t["robot_mode_end"] for t in trials],
        "steps": [t["steps"] for t in trials],
        "reflexes": sum(r["robot"]["reflexes"].values()),
        "injected": {k: v for k, v in (r["faults"] or {}).items() if v},
        "rejected": {k: v for k, v in r["robot"]["rejected_by_reason"].items() if v},
        "_trials": [{k: v for k, v in t.items() if k != "robot_errors"} for t in trials],
    }


def verdict(spec: str, length: str, c: dict) -> bool:
    """Whether the cell shows what it should (module docstring)."""
    if spec in SAFE_STOP:
        want = SAFE_STOP[spec]
        if want == "ESTOP":
            return set(c["end_modes"]) == {"ESTOP"} and c["success"] == 0
        return c["end_modes"][0] == want and c["end_modes"][1] == "ENABLED"
    ok = set(c["end_modes"]) == {"ENABLED"} and c["reflexes"] == 0
    return ok and (length != "full" or c["success"] == c["trials"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--auth", action="store_true", help="also run each cell authenticated")
    ap.add_argument("--out", default="results/hil/fault_matrix.json")
    args = ap.parse_args(argv)
    from rtctl.progress import Progress

    os.environ.setdefault(_KEY_ENV, bytes(range(90, 122)).hex())
    specs = (*SURVIVABLE, *SAFE_STOP)
    bar = Progress(len(specs) * len(LENGTHS), desc="fault matrix", unit="cell")
    rows, t0 = [], time.monotonic()
    for spec in specs:
        for length, s in LENGTHS.items():
            c = cell(spec, s, auth=False)
            row = {"spec": spec, "length": length, **c, "as_expected": verdict(spec, length, c)}
            if args.auth:
                a = cell(spec, s, auth=True)
                row["auth_as_expected"] = verdict(spec, length, a)
                row["auth_trials_identical"] = a["_trials"] == c["_trials"]
                row["auth_rejected"] = a["rejected"]
            row.pop("_trials")
            rows.append(row)
            bar.update()
    bar.close()
    result = {
        "machine": machine(),
        "wall_s": round(time.monotonic() - t0, 1),
        "cells": rows,
        "all_as_expected": all(r["as_expected"] for r in rows),
    }
    if args.auth:
        result["auth_all_as_expected"] = all(r["auth_as_expected"] for r in rows)
        result["auth_all_identical"] = all(r["auth_trials_identical"] for r in rows)
    save_json(result, args.out)
    for r in rows:
        extra = "" if not args.auth else f"  auth same: {r['auth_trials_identical']}"
        print(
            f"{r['spec']:<62} {r['length']:>4}  {r['success']}/{r['trials']} ok  "
            f"{','.join(sorted(set(r['end_modes'])))}  expected: {r['as_expected']}{extra}"
        )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
