"""What the live view costs the control loop: per-step latency with the view off and on.

    python -m benchmarks.view_overhead [--cycles 40000] [--block 400] [--rate 250] [--seed 0]
                                       [--client sse|browser] [--rt-priority P] [--out F.json]

One lockstep HIL run (``hil.run``'s rig: RT mode on the shipped model, the virtual bus, the
seeded simulated operator, as fast as the CPU allows) with a :class:`hil.view.LiveView` started
and a reader on it: a Server-Sent Events client reading every frame (``--client sse``, its own
process, as a browser is) or the page itself in headless Chromium (``--client browser``: the
reader with its rendering, which shares the machine's cores with the loop). The cycles
alternate in blocks of ``--block``: view off (``offer`` not called; the view's process idle)
and view on (``offer(rig)`` every cycle, frames built at 20 Hz and streamed to the reader), so
both see the same trials, the same machine load and the same warm caches.

Reported for each: the controller's step latency (``StepRecord.compute_us`` of the steps that
ran the controller) and the whole cycle's wall time (operator, driver, robot and, when on,
``offer``), p50 / p99 / p99.9 / max [us], and the on / off ratio; the cost of ``offer``
itself; the step's p50 / p99 ratios of each on block to the off block before it (median and
quartiles over the pairs: robust to a load that drifts during the run) beside the same ratios
of each off block to the off block before that (the comparison's own noise, with no view
involved); the frames the view built, sent and dropped, and the frames the reader took.
Saved to ``--out`` (default ``results/hil/view_overhead.json``).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

import numpy as np

from benchmarks._machine import loadavg, machine, save_json
from hil.view.chromium import CHROME_FLAGS, CHROMEDRIVER, CHROMIUM

#: The SSE client (its own process): reads ``/events`` until stdin closes, then prints
#: ``frames bytes``.
CLIENT = r"""
import sys, threading, urllib.request
n = [0, 0]
def read():
    with urllib.request.urlopen(sys.argv[1] + "events") as r:
        for line in r:
            if line.startswith(b"data: "):
                n[0] += 1
                n[1] += len(line)
threading.Thread(target=read, daemon=True).start()
sys.stdin.read()
print(n[0], n[1], flush=True)
"""


def _pcts(a: list[float]) -> dict:
    x = np.asarray(a, dtype=np.float64)
    if x.size == 0:
        return {"n": 0}
    p = np.percentile(x, [50, 99, 99.9])
    return {
        "n": int(x.size),
        "p50": round(float(p[0]), 1),
        "p99": round(float(p[1]), 1),
        "p99_9": round(float(p[2]), 1),
        "max": round(float(x.max()), 1),
    }


def _ratio(on: dict, off: dict) -> dict:
    return {k: round(on[k] / off[k], 3) for k in ("p50", "p99", "p99_9") if off.get(k)}


def _pairs(blocks: list[tuple[bool, list[float]]], gap: int, on_second: bool) -> dict:
    """Ratios of a block's p50 and p99 to those of the view-off block ``gap`` blocks before
    it, for the second blocks that are on (``on_second``) or off: median and quartiles over
    the pairs (a load that drifts during the run moves both blocks of a pair alike)."""
    r50, r99 = [], []
    for (on_a, a), (on_b, b) in zip(blocks, blocks[gap:], strict=False):
        if on_a or on_b != on_second or len(a) < 20 or len(b) < 20:
            continue
        pa, pb = np.percentile(a, [50, 99]), np.percentile(b, [50, 99])
        r50.append(pb[0] / pa[0])
        r99.append(pb[1] / pa[1])
    q = [25, 50, 75]
    return {
        "pairs": len(r50),
        "p50_ratio_q25_median_q75": np.round(np.percentile(r50, q), 3).tolist() if r50 else None,
        "p99_ratio_q25_median_q75": np.round(np.percentile(r99, q), 3).tolist() if r99 else None,
    }


class SSEClient:
    """:data:`CLIENT` in its own process, reading every frame."""

    def __init__(self, url: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-c", CLIENT, url],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )

    def finish(self) -> dict:
        out, _ = self.proc.communicate("", timeout=30)
        frames, nbytes = (int(v) for v in out.split())
        return {"kind": "sse", "frames": frames, "bytes": nbytes}


class BrowserClient:
    """The page itself in headless Chromium (Debian's, through selenium, the browser test's
    flags), drawing every frame it gets."""

    FLAGS = CHROME_FLAGS

    def __init__(self, url: str) -> None:
        import tempfile

        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service

        opts = webdriver.ChromeOptions()
        opts.binary_location = str(CHROMIUM)
        self.profile = tempfile.mkdtemp(prefix="rtctl-view-bench-")
        for flag in (*self.FLAGS, f"--user-data-dir={self.profile}"):
            opts.add_argument(flag)
        self.drv = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=opts)
        self.drv.get(url)
        self.cpu0, self.t0 = self.cpu_s(), time.monotonic()

    def cpu_s(self) -> float:
        """CPU time [s] of this browser's processes so far (those started with its profile)."""
        import glob
        import os

        tick, total = os.sysconf("SC_CLK_TCK"), 0.0
        for d in glob.glob("/proc/[0-9]*"):
            try:
                if self.profile.encode() not in open(f"{d}/cmdline", "rb").read():
                    continue
                stat = open(f"{d}/stat").read()
            except OSError:
                continue
            fields = stat[stat.rindex(")") + 2 :].split()
            total += (int(fields[11]) + int(fields[12])) / tick  # utime + stime
        return total

    def finish(self) -> dict:
        import shutil

        try:
            cpu = (self.cpu_s() - self.cpu0) / (time.monotonic() - self.t0)
            frames = self.drv.execute_script("return window.rtView ? window.rtView.frames : 0")
            error = self.drv.execute_script("return window.rtView && window.rtView.drawError")
        finally:
            self.drv.quit()
            shutil.rmtree(self.profile, ignore_errors=True)
        return {
            "kind": "browser",
            "frames_drawn": int(frames),
            "cpu_share_of_one_core": round(cpu, 3),
            "draw_error": error,
        }


def measure(
    cycles: int, block: int, rate: float, seed: int, model: str, client: str, rt_priority: int
) -> dict:
    """The run of the module docstring; returns the result dict. ``rt_priority``: the loop
    (not the view's process, nor the reader, started before) under ``SCHED_FIFO`` at this
    priority (0: the normal scheduler)."""
    from hil.run.config import RunConfig
    from hil.run.lockstep import _build
    from hil.view import LiveView
    from rtctl.realtime import prepare_realtime, release_realtime

    cfg = RunConfig(mode="rt", model=model, rounds=10_000, seed=seed, rate_hz=rate)
    rig = _build(cfg, gui=False)
    view = LiveView(port=0).start()
    reader = BrowserClient(view.url) if client == "browser" else SSEClient(view.url)
    samples: dict[str, dict[str, list[float]]] = {
        m: {"step": [], "cycle": []} for m in ("off", "on")
    }
    offer_us: list[float] = []
    blocks: list[tuple[bool, list[float]]] = []  # (on, step latencies) per block
    clock = time.perf_counter
    s, d, o = rig.session, rig.driver, rig.operator
    n = 0
    t_start = time.monotonic()
    setup = None
    try:
        time.sleep(1.0)  # the client connects
        setup = prepare_realtime(rt_priority, freeze_gc=False)
        while n < cycles and not s.done:
            s.begin()
            present = list(s.present)
            d.begin_trial(s.home, [cfg.cubes[i] for i in present])
            rig.robot.cycle()
            s.start()
            o.begin_trial(s.round, present, s.x)
            going = True
            while going and n < cycles:
                on = (n // block) % 2 == 1
                if n % block == 0:
                    blocks.append((on, []))
                t0 = clock()
                if s.k % o.every == 0:
                    o.tick(s.x)
                rec = d.cycle()
                going = s.cycle()
                rig.cycles += 1
                if on:
                    t1 = clock()
                    view.offer(rig)
                    offer_us.append((clock() - t1) * 1e6)
                dt = (clock() - t0) * 1e6
                m = samples["on" if on else "off"]
                m["cycle"].append(dt)
                if rec.status <= 1:  # the controller ran (OK or IDLE)
                    m["step"].append(rec.compute_us)
                    blocks[-1][1].append(rec.compute_us)
                n += 1
            s.end(o.instruction())
        wall = time.monotonic() - t_start
        stats = view.stats()
    finally:
        if setup is not None:
            release_realtime(setup)
        got = reader.finish()
        view.close()
        rig.close()
    res: dict = {"off": {}, "on": {}}
    for mode in ("off", "on"):
        for k in ("step", "cycle"):
            res[mode][f"{k}_us"] = _pcts(samples[mode][k])
    return {
        "cycles": n,
        "block": block,
        "rate_hz": rate,
        "seed": seed,
        "model": model,
        "setup": setup,
        "wall_s": round(wall, 1),
        "trials": len(s.trials),
        **res,
        "ratio_on_over_off": {
            "step_us": _ratio(res["on"]["step_us"], res["off"]["step_us"]),
            "cycle_us": _ratio(res["on"]["cycle_us"], res["off"]["cycle_us"]),
        },
        # each on block against the off block before it, and (the noise of the comparison
        # itself) each off block against the off block two before it
        "step_us_paired_blocks": {
            "on_over_off": _pairs(blocks, 1, True),
            "off_over_off": _pairs(blocks, 2, False),
        },
        "offer_us": _pcts(offer_us),
        "view": stats,
        "client": got,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=40_000)
    ap.add_argument("--block", type=int, default=400, help="cycles per off / on block")
    ap.add_argument("--rate", type=float, default=250.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--model", default="rt-operators")
    ap.add_argument(
        "--client",
        choices=("sse", "browser"),
        default="sse",
        help="what reads the view: an SSE client process, or the page in headless Chromium",
    )
    ap.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        help="run the loop under SCHED_FIFO at this priority (0: no), as hil.run --rt-priority",
    )
    ap.add_argument("--out", default="results/hil/view_overhead.json")
    args = ap.parse_args(argv)
    load0 = loadavg()
    r = measure(
        args.cycles, args.block, args.rate, args.seed, args.model, args.client, args.rt_priority
    )
    r = {
        "command": "python -m benchmarks.view_overhead " + " ".join(argv or sys.argv[1:]),
        "machine": machine(),
        "loadavg": {"start": load0, "end": loadavg()},
        **r,
    }
    for mode in ("off", "on"):
        st, cy = r[mode]["step_us"], r[mode]["cycle_us"]
        print(
            f"view {mode:3s}: step p50 {st['p50']:7.1f} p99 {st['p99']:7.1f} "
            f"p99.9 {st['p99_9']:7.1f} us ({st['n']} steps); "
            f"cycle p50 {cy['p50']:7.1f} p99 {cy['p99']:7.1f} us"
        )
    ratio = r["ratio_on_over_off"]
    print(f"on / off: step {ratio['step_us']}, cycle {ratio['cycle_us']}")
    for k, v in r["step_us_paired_blocks"].items():
        print(f"paired blocks, step {k} (q25, median, q75): {v}")
    print(f"offer: {r['offer_us']}")
    print(f"view: {r['view']}; client: {r['client']}")
    save_json(r, args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
