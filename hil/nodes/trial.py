"""Trial records, the grasp trigger and the per-run summary, what every runner books
(:class:`hil.nodes.session.TrialSession`) and reports (:mod:`hil.run.report`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


def grasp_trigger(x: np.ndarray, cubes: np.ndarray, present: list[int]) -> int | None:
    """The cube grasped at grasp point ``x (3,) [m]``, or ``None`` (spec §1.8)."""
    if not present or x[2] >= 0.1:
        return None
    d = np.linalg.norm(cubes[present, :2] - x[:2], axis=1)
    return present[int(np.argmin(d))] if d.min() < 0.07 else None


@dataclass
class Contacts:
    """A trial's contacts between the arm and the scene's obstacles: ``cycles`` control cycles
    in contact, ``episodes`` separate contacts (a run of cycles in contact counts once),
    ``first_s`` when the first began [s] from the trial's start (``None``: no contact) and the
    deepest penetration [m]. A trial with any contact is a collision."""

    cycles: int = 0
    episodes: int = 0
    first_s: float | None = None
    max_penetration_m: float = 0.0

    @property
    def collision(self) -> bool:
        """Whether the arm touched an obstacle in the trial."""
        return self.cycles > 0


@dataclass
class Trial:
    """One trial: the instructed ``goal`` cube (after a switch, ``switch_goal``), the cube
    ``grasped`` (``None``: none before the time limit), ``time_s`` from the first press to the
    trigger, ``inputs`` (0.1 s operator ticks with a button held), grasp-point ``path_m`` and the
    ``straight_m`` line from the start to above the target, control ``steps``, the robot's mode
    at the end and every error flag it raised in the trial (``robot_errors``: an e-stop or fault
    cleared by a reset stays in it); ``path``/``buttons`` only when recorded (``hil.run``'s
    ``record_paths``); ``contacts`` only on a table with obstacles (:class:`Contacts`)."""

    round: int
    goal: int | None
    grasped: int | None
    success: bool
    time_s: float
    inputs: int
    path_m: float
    straight_m: float
    steps: int
    robot_mode_end: str
    robot_errors: int
    switch_goal: int | None = None
    switch_tick: int | None = None
    path: list[list[float]] | None = None
    buttons: list[list[float]] | None = None
    contacts: Contacts | None = None


def trial_dict(trial: Trial) -> dict:
    """A trial as a JSON-ready dict; ``contacts`` left out where the table has no obstacles
    (so an open table's records read as they did before obstacles)."""
    d = asdict(trial)
    if d["contacts"] is None:
        del d["contacts"]
    else:
        d["contacts"]["collision"] = trial.contacts.collision  # type: ignore[union-attr]
    return d


def summarize(trials: list[dict], rounds: int) -> dict:
    """Per-run summary of trial dicts: counts, means over successful trials, path per round."""
    ok = [t for t in trials if t["success"]]
    booked = [t["contacts"] for t in trials if t.get("contacts") is not None]
    contact = {"collisions": sum(c["cycles"] > 0 for c in booked)} if booked else {}
    return {
        **contact,
        "trials": len(trials),
        "success": len(ok),
        "time_s_mean": float(np.mean([t["time_s"] for t in ok])) if ok else None,
        "inputs_mean": float(np.mean([t["inputs"] for t in ok])) if ok else None,
        "path_per_round_m": [
            sum(t["path_m"] for t in trials if t["round"] == r) for r in range(rounds)
        ],
        "path_over_straight": float(
            np.sum([t["path_m"] for t in ok]) / np.sum([t["straight_m"] for t in ok])
        )
        if ok
        else None,
    }
