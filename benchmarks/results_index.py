"""The index of ``results/``: every file with what it shows, the command that made it and the
commit it was measured at, and the README's "results at a glance" table, read from the files.

    python -m benchmarks.results_index          # writes results/README.md and the README's table
    python -m benchmarks.results_index --check  # exit 1 when either is out of date (the tests)

Nothing here is typed by hand but the claims' wording and the paper's numbers: every value is
read from its results file when the index is made, so a rerun that changes a file changes the
index and the README with it (``--check`` fails until they are regenerated).
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
INDEX = RESULTS / "README.md"
README = ROOT / "README.md"
BEGIN, END = "<!-- results-at-a-glance: begin -->", "<!-- results-at-a-glance: end -->"

#: What each kind of results file holds (the folder under results/).
KINDS = {
    "data": "the data generators: distribution against the authors', throughput, Ray",
    "prediction": "open-loop prediction: accuracy, ablations, the physics anchor, training cost",
    "latency": "the predictor's and the controller's step latency, same-run A/Bs, libfranka limits",
    "realtime": "real-time HIL soaks against the machine's own floor",
    "hil": "the HIL harness: the fault matrix, the authenticated mode's cost, the live view",
    "studies": "the paper's experiments and the shared-autonomy benchmark (rtctl study NAME)",
}

#: What a file shows, by name pattern (the first match); ``{stem}`` is the file's stem.
CLAIMS: list[tuple[str, str]] = [
    ("datagen_distribution*", "our generator's distribution beside the authors' reference set"),
    ("datagen_throughput*", "MMC generator throughput, trajectories/s on 2 workers"),
    ("traj100k*", "the full 100k dataset: shards, attempts, wall time"),
    ("opdata_throughput*", "operator-data generator: kinematic harness vs HIL, throughput"),
    ("ray_overhead*", "generation through Ray against the local pool"),
    ("operator_styles*", "the simulated operators' styles tuned in teleop"),
    ("rt_traj100k_*", "Table I models evaluated ({stem})"),
    ("rt_run1_*", "the paper's configuration (K = 25) evaluated ({stem})"),
    ("rt_ablation*", "what was tried on the RT model's latent and inputs"),
    ("rt_anchor_fit*", "the physics anchor's gains, fitted on tuning data"),
    ("rt_anchor_*", "open loop, model alone vs anchored ({stem})"),
    ("rt_obstacles_anchor_fit*", "rt-obstacles' physics anchor, fitted on tuning data"),
    ("rt_obstacles_*", "open loop, rt-operators vs rt-obstacles ({stem})"),
    ("anchor_tradeoff_*", "one anchor gain swept from constant velocity to the model ({stem})"),
    ("switch_probe*", "a switch between constant velocity and the model, learned from the history"),
    ("rt_opdata_*", "operator-trained model candidates evaluated ({stem})"),
    ("rt_opgoal_*", "the goal-aware model evaluated ({stem})"),
    ("rt_operators_probes*", "short training probes of the operator model (records)"),
    ("ablations", "a K = 2 / 3 latent and an ADE loss tried on the operator model"),
    ("rt_probe*", "closed-loop probe of model variants"),
    ("train_throughput*", "training throughput per model kind"),
    ("predictor_latency*", "prediction latency, onnxruntime vs PyTorch eager"),
    ("anchor_cost*", "one prediction with the model's own path, the regime gains, the gate"),
    ("bench_step_ab*", "Controller.step() latency, same-run A/B against a base revision"),
    ("step_ab_*", "the plain step, same-run A/B and bit-for-bit trace ({stem})"),
    ("bench_step*", "Controller.step() latency per step kind ({stem})"),
    ("cold_start*", "model calls hot, after control steps and after a sleep"),
    ("latency_floor*", "what this machine allows: fixed-work, onnxruntime and numpy floors"),
    ("ort_in_loop*", "one onnxruntime or numpy call inside the paced 1 kHz loop vs back to back"),
    ("libfranka_*", "packets outside the FCI limits in the libfranka example ({stem})"),
    ("closed_loop_check*", "closed-loop check of model variants in the HIL"),
    ("hil_soak.json", "real-time soak: every variant and rate, misses and worst lateness"),
    ("hil_soak_*", "10-minute real-time soak, late starts over the floor ({stem})"),
    ("fault_matrix*", "every fault class at four trial lengths, plain and authenticated"),
    ("secoc_cost*", "the authenticated mode's cost per frame and per round"),
    ("view_overhead*", "the live view's cost to the loop ({stem})"),
    ("view_screenshot*", "the live view, taken by the browser test"),
    ("study_accuracy*", "Table I: prediction accuracy"),
    ("model_swap*", "one benchmark method with two models, operator by operator ({stem})"),
    ("arms_benchmark*", "the benchmark's paper and cluttered cells on each arm, RT vs teleop"),
    ("same_runs*", "two benchmark runs compared trial for trial ({stem})"),
    ("ur_rtde_speedj*", "the UR5e speedJ example at 500 Hz: commands outside the limits"),
    ("kinova_jaco2_velocity*", "the Jaco 2 example at 100 Hz: commands outside the limits"),
    ("study_shared_autonomy_benchmark*", "the shared-autonomy benchmark ({stem})"),
    ("study_shared_autonomy*", "Table II: shared autonomy, 10 simulated operators"),
    ("study_belief*", "goal beliefs on replayed trials"),
    ("study_intent*", "Fig. 8(b): change of intent ({stem})"),
    ("shared_autonomy_*", "the shared-autonomy study's tuning and calibration ({stem})"),
]

#: The command of files that do not record their own (by name pattern).
COMMANDS: list[tuple[str, str]] = [
    ("rt_traj100k_reference*", "rtctl evaluate ... --data data/authors_generator_200.npz"),
    ("rt_traj100k_test*", "rtctl evaluate ... --data data/traj100k"),
    ("rt_run1_*", "rtctl evaluate models/rt-traj100k-run1/model.pt --data ..."),
    ("rt_anchor_fit*", "rtctl anchor ... --report results/prediction/rt_anchor_fit.json"),
    ("rt_anchor_*", "rtctl evaluate rt-operators runs/rt-operators-own.onnx --data ..."),
    ("rt_obstacles_anchor_fit*", "rtctl anchor runs/rt-opobs-own.onnx ... --report ..."),
    ("rt_obstacles_*", "rtctl evaluate rt-operators rt-obstacles --data ... (docs/obstacles.md)"),
    ("rt_opdata_*", "rtctl evaluate ... --data data/op4000 | data/mmc5k-s7"),
    ("rt_opgoal_*", "rtctl evaluate ... --data data/op4000 | data/mmc5k-s7"),
    ("anchor_tradeoff_*", "python -m benchmarks.anchor_tradeoff"),
    ("rt_operators_probes*", "rtctl train ... (each record names its command)"),
    ("ablations", "rtctl train ... and rtctl evaluate ... (docs/physics-anchor.md)"),
    ("libfranka_*", "python examples/libfranka_callback.py --seconds 60 --pattern tour --json"),
    ("closed_loop_check*", "python -m benchmarks.closed_loop_check"),
    ("fault_matrix*", "python -m benchmarks.fault_matrix --auth"),
    ("view_screenshot*", "pytest tests/hil/test_view_browser.py"),
    ("shared_autonomy_*", "rtctl study shared-autonomy --benchmark --tuning ..."),
    ("study_shared_autonomy_benchmark_*", "rtctl study shared-autonomy --benchmark ..."),
    ("study_intent_rt_traj100k*", "rtctl study intent --model rt-traj100k"),
    ("study_intent_trajectories*", "rtctl study intent (its recorded trajectories)"),
    ("study_belief*", "rtctl study belief"),
    ("opdata_throughput*", "python -m benchmarks.opdata_throughput"),
    ("secoc_cost*", "python -m benchmarks.secoc_cost"),
]


def _pct(x: float) -> str:
    return f"{100 * x:.0f} %"


def _signed(x: float, unit: str = "") -> str:
    return f"{x:+.2f}{unit}".replace("-", "−")


def _ci(d: dict[str, Any], unit: str = " s") -> str:
    lo, hi = d["ci95"]
    return f"{_signed(d['diff'], unit)} [{_signed(lo)}, {_signed(hi)}]"


@dataclass(frozen=True)
class Glance:
    """One row of the README's table: a claim, our value read from ``file``, the paper's."""

    claim: str
    file: str
    value: Callable[[Any], str]
    paper: str
    command: str


def _acc_row(d: dict, row: str) -> dict:
    return next(r for r in d["rows"] if r["id"] == row)["ours"]["test"]["t8"]


def _intent(d: dict, name: str, eps: float) -> float:
    rows = d["estimators"][name]["robustness"]
    return next(r["mean"] for r in rows if abs(r["epsilon_m"] - eps) < 1e-9)


GLANCE: tuple[Glance, ...] = (
    Glance(
        "Table I: RT most-likely ADE / FDE, t = 8 [mm] (our 10k test split)",
        "studies/study_accuracy.json",
        lambda d: "{ade_mm:.2f} / {fde_mm:.2f}".format(**_acc_row(d, "rt_most_likely")),
        "30.58 / 49.94 (its data)",
        "rtctl study accuracy",
    ),
    Glance(
        "Table II: RT vs teleop, time per trial",
        "studies/study_shared_autonomy.json",
        lambda d: f"{d['relative_change_vs_teleop_pct']['rt']['time_s']:+.1f} %".replace("-", "−"),
        "−23.4 %",
        "rtctl study shared-autonomy --workers 2",
    ),
    Glance(
        "Table II: RT vs teleop, path per round",
        "studies/study_shared_autonomy.json",
        lambda d: f"{d['relative_change_vs_teleop_pct']['rt']['path_m']:+.1f} %".replace("-", "−"),
        "−19.2 %",
        "rtctl study shared-autonomy --workers 2",
    ),
    Glance(
        "Benchmark (25 cells): RT success, time per trial",
        "studies/study_shared_autonomy_benchmark.json",
        lambda d: (
            f"{_pct(d['overall']['rt']['success'])}, {d['overall']['rt']['time_s']:.2f} s"
            f" (teleop {_pct(d['overall']['teleop']['success'])},"
            f" {d['overall']['teleop']['time_s']:.2f} s)"
        ),
        "–",
        "rtctl study shared-autonomy --benchmark --workers 2",
    ),
    Glance(
        "Benchmark: RT's share of its oracle's time gain",
        "studies/study_shared_autonomy_benchmark.json",
        lambda d: _pct(d["overall"]["rt"]["captured_time"]),
        "–",
        "rtctl study shared-autonomy --benchmark --workers 2",
    ),
    Glance(
        "Benchmark: RT − MaxEnt (state-updating), time [95 % interval]",
        "studies/study_shared_autonomy_benchmark.json",
        lambda d: _ci(d["overall"]["rt"]["time_vs_maxent"]),
        "–",
        "rtctl study shared-autonomy --benchmark --workers 2",
    ),
    Glance(
        "Benchmark: what the learned trajectory adds, RT − RT with constant velocity",
        "studies/study_shared_autonomy_benchmark.json",
        lambda d: _ci(d["overall"]["rt"]["model_contribution"]["rt-cv"]["time_s"]),
        "–",
        "rtctl study shared-autonomy --benchmark --workers 2",
    ),
    Glance(
        "Benchmark: the most a model could add, oracle − RT with constant velocity / "
        "the learned path once the goal is known",
        "studies/study_shared_autonomy_benchmark.json",
        lambda d: " / ".join(
            _ci(d["overall"]["rt-oracle"]["ceiling"][b]["time_s"])
            for b in ("rt-cv", "rt-oracle-cv")
        ),
        "–",
        "rtctl study shared-autonomy --benchmark --methods ...,rt-oracle-cv --workers 2",
    ),
    Glance(
        "Other arms, paper + cluttered cells: RT − teleop time, UR5 / UR5e / Jaco 2",
        "robots/arms_benchmark.json",
        lambda d: " / ".join(
            _signed(d["arms"][a]["rt_minus_teleop"]["time_s"]["diff"], " s")
            for a in ("ur5", "ur5e", "jaco2")
        ),
        "–",
        "python -m studies.shared_autonomy.arms --bench ...",
    ),
    Glance(
        "Open loop, held-out operators: ML ADE ÷ constant velocity's, all / constant-input windows",
        "prediction/rt_anchor_heldout.json",
        lambda d: "{:.2f}× / {:.2f}×".format(
            d["protocols"]["t8"]["ratio_to_constant_velocity"]["rt-operators"]["ade"],
            d["protocols"]["t8"]["constant_input"]["ratio_to_constant_velocity"]["rt-operators"][
                "ade"
            ],
        ),
        "–",
        "rtctl evaluate rt-operators --data data/op4000",
    ),
    Glance(
        "Change of intent: goal accuracy at 10 mm noise, RT (shipped filter) / MaxEnt",
        "studies/study_intent.json",
        lambda d: f"{_intent(d, 'rt_filter', 0.01):.3f} / {_intent(d, 'maxent', 0.01):.3f}",
        "RT better at ≤ 10 mm",
        "rtctl study intent",
    ),
    Glance(
        "Prediction call, onnxruntime vs PyTorch eager (p50)",
        "latency/predictor_latency.json",
        lambda d: (
            f"{d['latency']['onnxruntime_ml']['p50_ms']:.2f} ms, "
            f"{d['speedup_p50']['k1_ml']:.1f}× faster"
        ),
        "–",
        "python -m benchmarks.predictor_latency --calls 10000",
    ),
    Glance(
        "Real-time HIL at 1 kHz, 10 min: late starts ÷ the machine's empty loop",
        "realtime/hil_soak_1000_10min_latestart.json",
        lambda d: f"{next(iter(d['late_start_share_over_floor'].values())):.2f}× (target ≤ 2×)",
        "–",
        "python -m benchmarks.hil_soak --minutes 10 --rate 1000 ... --split worker",
    ),
    Glance(
        "MMC data generator, 2 workers",
        "data/datagen_throughput.json",
        lambda d: f"{d['trajectories_per_s']:.1f} trajectories/s",
        "–",
        "python -m benchmarks.datagen_throughput --n 2000 --workers 2",
    ),
)


def files() -> list[Path]:
    """Every results file (a folder of records counts as one), in order."""
    out = []
    for kind in sorted(p for p in RESULTS.iterdir() if p.is_dir()):
        out += sorted(p for p in kind.iterdir() if p.name != "README.md")
    return out


def _first(table: list[tuple[str, str]], name: str) -> str | None:
    return next((text for pat, text in table if fnmatch.fnmatch(name, pat)), None)


def _recorded(path: Path) -> dict[str, Any]:
    for p in (path, path.with_suffix(".json")):
        if p.suffix == ".json" and p.is_file():
            try:
                d = json.loads(p.read_text())
            except ValueError:
                return {}
            return d if isinstance(d, dict) else {}
    return {}


def command(path: Path) -> str:
    """The command that made ``path``: as the file (or its JSON) records it, else the table's."""
    d = _recorded(path)
    cmd = d.get("command") or d.get("provenance", {}).get("command")
    if not cmd and isinstance(d.get("argv"), list):
        cmd = " ".join(d["argv"])
    cmd = cmd or _first(COMMANDS, path.name)
    if not cmd:
        raise SystemExit(f"{path.relative_to(ROOT)}: records no command, and none is listed")
    return " ".join(str(cmd).split())


def claim(path: Path) -> str:
    text = _first(CLAIMS, path.name)
    if text is None:
        raise SystemExit(f"{path.relative_to(ROOT)}: no claim for it in benchmarks/results_index")
    return text.format(stem=path.stem)


def commit(path: Path) -> str:
    """The commit the file was measured at, as it records it, else the last that changed it."""
    d = _recorded(path)
    rec = d.get("provenance", {}).get("git_commit") or d.get("machine", {}).get("git_commit")
    if rec:
        return str(rec)[:7]
    r = subprocess.run(
        ["git", "log", "-1", "--format=%h", "--", str(path)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    return r.stdout.strip()[:7] or "–"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def index_markdown(with_commits: bool = True) -> str:
    lines = [
        "# Results",
        "",
        "Every measurement the project reports, by kind. Made by `python -m "
        "benchmarks.results_index` from the files themselves (a test fails when it is out of "
        "date); the README's table of headline numbers is read from the same files. Superseded "
        "runs are in git history, not here.",
        "",
    ]
    by_kind: dict[str, list[Path]] = {}
    for p in files():
        by_kind.setdefault(p.parent.name, []).append(p)
    for kind, paths in by_kind.items():
        lines += [f"## {kind}/", "", KINDS.get(kind, ""), ""]
        lines += ["| file | what it shows | command | commit |", "|---|---|---|---|"]
        for p in paths:
            name = p.name + ("/" if p.is_dir() else "")
            c = commit(p) if with_commits else "…"
            lines.append(f"| [{name}]({kind}/{name}) | {claim(p)} | `{_cell(command(p))}` | {c} |")
        lines.append("")
    lines += ["## Headline numbers (the README's table)", ""]
    lines += glance_table(link_prefix="")
    return "\n".join(lines).rstrip() + "\n"


def glance_values() -> list[str]:
    return [g.value(json.loads((RESULTS / g.file).read_text())) for g in GLANCE]


def glance_table(link_prefix: str = "results/") -> list[str]:
    rows = ["| claim | ours | the paper | file | command |", "|---|---|---|---|---|"]
    for g, v in zip(GLANCE, glance_values(), strict=True):
        rows.append(
            f"| {g.claim} | **{v}** | {g.paper} | [{Path(g.file).name}]({link_prefix}{g.file}) "
            f"| `{_cell(g.command)}` |"
        )
    return rows


def readme_with_table(text: str) -> str:
    if BEGIN not in text or END not in text:
        raise SystemExit(f"README.md: no {BEGIN} ... {END} block for the table")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return head + BEGIN + "\n" + "\n".join(glance_table()) + "\n" + END + tail


def _strip_commits(text: str) -> str:
    return "\n".join(
        line.rsplit("|", 2)[0] if line.startswith("| [") else line for line in text.splitlines()
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="fail when an index is out of date")
    args = ap.parse_args(argv)
    index, readme = index_markdown(), readme_with_table(README.read_text())
    if args.check:
        stale = []
        if not INDEX.is_file() or _strip_commits(INDEX.read_text()) != _strip_commits(index):
            stale.append("results/README.md")
        if README.read_text() != readme:
            stale.append("README.md's results table")
        if stale:
            print(f"out of date: {', '.join(stale)}; run python -m benchmarks.results_index")
            return 1
        return 0
    INDEX.write_text(index)
    README.write_text(readme)
    print(f"wrote {INDEX.relative_to(ROOT)} ({len(files())} files) and README.md's table")
    return 0


if __name__ == "__main__":
    sys.exit(main())
