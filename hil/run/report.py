"""What a HIL run reports: :class:`RunReport`, produced by both runners (the lockstep
:func:`hil.run.run` and :func:`hil.run.processes.run_processes`), the same fields either way.

:meth:`RunReport.to_dict` is the JSON of ``hil.run --json`` / ``--out``: ``mode``, ``model``,
``seed``, ``rate_hz``, ``interface``, ``channel``, ``trials`` (one :class:`hil.nodes.trial.Trial`
each), ``summary`` (:func:`hil.nodes.trial.summarize`), ``robot`` (its mode at the end, commands
accepted / rejected and why, the reflexes it tripped by libfranka's names, late commands),
``driver`` (frames received, rejected and why, holds, commands sent, trial starts that left an
e-stopped robot alone), ``driver_log_steps`` (driver steps run), ``cycles`` (control cycles),
``faults`` (what was injected, or ``None``), ``logged_frames`` (with a log), ``frames`` (sent
and received per node), ``realtime`` (the pacer's deadline misses and the process set-up, or
``None`` unpaced), ``step_latency_us`` (``p50``/``p99``/``max`` of the controller's compute
time, :mod:`hil.nodes.latency`), ``processes`` and ``nodes`` (the node processes' own reports).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from hil.nodes.trial import Trial, summarize, trial_dict

#: What :meth:`RunReport.lines` calls a trial's path and its straight line (``Trial.path_m``,
#: ``Trial.straight_m``; hil/nodes/session.py): the straight line is no lower bound on the path.
STRAIGHT_NOTE = (
    "path = the grasp point's travel; straight line = from its start to 0.095 m above the "
    "target cube's centre",
    "(the grasp triggers within 7 cm of that centre, below 0.1 m: a path can be shorter)",
)


@dataclass
class RunReport:
    """One run's results (module docstring); ``trials`` as :class:`~hil.nodes.trial.Trial`."""

    mode: str
    model: str | None
    seed: int
    rate_hz: float
    interface: str
    channel: str | None
    trials: list[Trial]
    summary: dict[str, Any]
    robot: dict[str, Any]
    driver: dict[str, Any]
    driver_log_steps: int
    cycles: int
    faults: dict[str, Any] | None
    logged_frames: int | None
    frames: dict[str, int]
    realtime: dict[str, Any] | None
    step_latency_us: dict[str, float | None]
    processes: bool = False
    nodes: dict[str, Any] | None = field(default=None, repr=False)
    #: the authenticated mode (``hil.bus.secoc``): the key's id and what each node's layer refused,
    #: by reason; ``None``: the plain protocol
    auth: dict[str, Any] | None = None
    #: a person at the controls (``hil.human``): the input device, why the session ended early
    #: (``halt``: ``"quit"`` or a lost device; ``None``: every trial ran), the recording;
    #: ``None``: the simulated operator
    human: dict[str, Any] | None = None

    @staticmethod
    def build(
        cfg,
        channel: str | None,
        trials: list[Trial],
        robot: dict[str, Any],
        driver: dict[str, Any],
        operator_sent: int,
        cycles: int,
        **rest: Any,
    ) -> RunReport:
        """The report of a run of ``cfg`` (a :class:`hil.run.config.RunConfig`) from the nodes'
        own reports: ``robot`` (:meth:`RobotNode.report` plus ``frames_sent``), ``driver``
        (:meth:`DriverNode.report`); ``rest``: faults, logged_frames, realtime, processes,
        nodes."""
        counters = driver["driver"]
        frames = {
            "robot_sent": robot["frames_sent"],
            "robot_received": robot["accepted"] + robot["rejected"],
            "driver_sent": counters["tx_command"],
            "driver_received": counters["rx_state"] + counters["rx_buttons"],
            "operator_sent": operator_sent,
        }
        keys = ("mode", "accepted", "rejected", "rejected_by_reason", "late_commands")
        return RunReport(
            mode=cfg.mode,
            model=cfg.model if cfg.mode == "rt" else None,
            seed=cfg.seed,
            rate_hz=cfg.rate_hz,
            interface=cfg.interface,
            channel=channel,
            trials=trials,
            summary=summarize([trial_dict(t) for t in trials], cfg.rounds),
            robot={k: robot[k] for k in keys} | {"reflexes": robot.get("reflexes", {})},
            driver=counters,
            driver_log_steps=driver["driver_log_steps"],
            cycles=cycles,
            frames=frames,
            step_latency_us=driver["step_latency_us"],
            faults=rest.pop("faults", None),
            logged_frames=rest.pop("logged_frames", None),
            realtime=rest.pop("realtime", None),
            **rest,
        )

    def to_dict(self) -> dict[str, Any]:
        """The run as JSON-ready dicts and lists (module docstring)."""
        d = asdict(self)
        d["trials"] = [trial_dict(t) for t in self.trials]
        return d

    def lines(self) -> list[str]:
        """A short human-readable account (``hil.run`` without ``--json``)."""
        s = self.summary
        out = [
            f"hil.run mode={self.mode} seed={self.seed} rate={self.rate_hz:g} Hz "
            f"bus={self.interface}:{self.channel}"
        ]
        if self.trials:
            out += [f"  {line}" for line in STRAIGHT_NOTE]
        for t in self.trials:
            out.append(
                f"  round {t.round} cube {t.goal}: {'ok ' if t.success else 'MISS'} "
                f"time {t.time_s:5.2f} s  inputs {t.inputs:3d}  path {t.path_m:.3f} m "
                f"(straight line {t.straight_m:.3f} m)"
                + (
                    f"  COLLISION {t.contacts.episodes}x, first at {t.contacts.first_s:.2f} s, "
                    f"{1000 * t.contacts.max_penetration_m:.1f} mm deep"
                    if t.contacts is not None and t.contacts.collision
                    else ""
                )
            )
        if s["time_s_mean"] is not None:
            out.append(
                f"  mean time {s['time_s_mean']:.2f} s, inputs {s['inputs_mean']:.1f}, path per "
                f"round {', '.join(f'{p:.3f}' for p in s['path_per_round_m'])} m, "
                f"path/straight line {s['path_over_straight']:.3f}; "
                f"{s['success']}/{s['trials']} trials succeeded"
            )
        if self.realtime:
            rt = self.realtime
            line = (
                f"  real time: {rt['deadline_misses']} of {rt['cycles']} cycles overran "
                f"({100 * rt['miss_share']:.3f} %, {rt['episodes']} episodes), worst "
                f"{rt['worst_lateness_ms']:.2f} ms"
            )
            if "late_starts" in rt:  # hil/run/pacing.py's late starts, and deadlines dropped
                line += (
                    f"; {rt['late_starts']} began late ({100 * rt['late_start_share']:.3f} %, "
                    f"> {rt['late_tolerance']:g} period), {rt['skipped']} dropped"
                )
            out.append(line)
        if self.human is not None:
            h = self.human
            out.append(
                f"  operator: a person, {h['device']}"
                + (f"; ended early: {h['halt']}" if h["halt"] else "")
                + (f"; recorded {h['recorded']} trials in {h['record']}" if h["record"] else "")
            )
        lat = self.step_latency_us
        step = "n/a" if lat["p50"] is None else f"p50 {lat['p50']:.0f} us, p99 {lat['p99']:.0f} us"
        out.append(
            f"  robot accepted {self.robot['accepted']} commands, rejected "
            f"{self.robot['rejected']}; step latency {step}"
        )
        if self.auth is not None:
            refused = {
                f"{node} {why}": n
                for node, counts in self.auth.items()
                if isinstance(counts, dict)
                for why, n in counts.items()
                if n
            }
            out.append(
                f"  authenticated frames (key {self.auth['key_id']}): "
                + (", ".join(f"{k} {v}" for k, v in refused.items()) or "nothing refused")
            )
        return out


def realtime_report(stats: dict[str, Any], setup: Any) -> dict[str, Any]:
    """The ``realtime`` part of a report from a pacer's ``PacerStats.as_dict()`` and the
    process set-up (:func:`rtctl.realtime.prepare_realtime`'s report)."""
    return {
        "deadline_misses": stats["misses"],
        "worst_lateness_ms": stats["worst_lateness_ms"],
        **stats,
        "setup": setup,
    }
