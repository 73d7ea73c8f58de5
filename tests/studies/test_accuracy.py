"""``rtctl study accuracy`` on a tiny dataset and seeded untrained models: rows, numbers,
agreement with ``rtctl evaluate``, the paper's numbers, errors."""

import json
import math
import re
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from export import checkpoint  # noqa: E402
from export.evaluate import evaluate  # noqa: E402
from export.model import ResidualLSTM, RobotTrajectron, RTConfig  # noqa: E402
from rtctl import data  # noqa: E402
from rtctl.errors import ConfigError, DataError  # noqa: E402
from studies.accuracy import cli, settings  # noqa: E402
from tests.export.test_features import random_set  # noqa: E402

PAPER = Path(__file__).resolve().parents[3] / "shared" / "paper" / "robot-trajectron.tex"


def write_dataset_dir(path: Path, n: int, seed: int) -> Path:
    """A one-shard dataset directory of ``n`` random-walk trajectories (20 Hz)."""
    path.mkdir(parents=True)
    sha = data.write_npz(path / "shard-00000.npz", random_set(n, seed))
    manifest = {
        "format": data.FORMAT_NAME,
        "format_version": data.FORMAT_VERSION,
        "complete": True,
        "shards": [{"file": "shard-00000.npz", "sha256": sha}],
    }
    (path / data.MANIFEST).write_text(json.dumps(manifest))
    return path


def save_model(path: Path, model: torch.nn.Module, kind: str, seed: int) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    checkpoint.save(path, model.eval(), kind, {"record": {"seed": seed, "epoch": 1}})
    return path


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Paths of a tiny dataset, a reference .npz and three seeded models, as study options."""
    d = tmp_path_factory.mktemp("acc")
    data.write_npz(d / "ref.npz", random_set(8, seed=1))
    torch.manual_seed(0)
    rt = save_model(d / "rt.pt", RobotTrajectron(RTConfig(K=1)), "rt", 0)
    torch.manual_seed(1)
    save_model(d / "run" / "model.pt", RobotTrajectron(), "rt", 1)  # K = 25, given as a run dir
    torch.manual_seed(2)
    lstm = save_model(d / "lstm.pt", ResidualLSTM(), "lstm", 2)
    opts = {
        "--data": str(write_dataset_dir(d / "data", 50, seed=0)),
        "--reference": str(d / "ref.npz"),
        "--rt": str(rt),
        "--rt-modes": str(d / "run"),
        "--lstm": str(lstm),
    }
    return d, opts


def argv(opts: dict, **changes) -> list[str]:
    merged = {**opts, **{"--" + k.replace("_", "-"): v for k, v in changes.items()}}
    return [x for kv in merged.items() for x in kv]


@pytest.fixture(scope="module")
def study(inputs):
    d, opts = inputs
    out = d / "out"
    assert cli.main([*argv(opts), "--quick", "--quiet", "--out", str(out)]) == 0
    return json.loads((out / "study_accuracy.json").read_text()), (out / "study_accuracy.md")


def test_every_row_is_there_with_finite_numbers_on_both_sets(study):
    result, _ = study
    assert [r["id"] for r in result["rows"]] == [r.id for r in settings.ROWS]
    labels = {r["id"]: r["label"] for r in result["rows"]}
    assert labels["rt_best_of_modes"] == "RT best-of-25 modes"
    assert labels["rt_best_of_samples"] == "RT best-of-20 samples"
    for row in result["rows"]:
        assert set(row["ours"]) == {"test", "reference"}
        for per_set in row["ours"].values():
            v = per_set["t8"]
            assert math.isfinite(v["ade_mm"]) and math.isfinite(v["fde_mm"])
            assert v["ade_mm"] > 0 and v["fde_mm"] > 0
    assert result["datasets"]["test"]["trajectories"] == 5  # the 10 % test split of 50
    assert result["datasets"]["reference"]["trajectories"] == 8
    assert result["models"]["rt_modes"]["path"].endswith("model.pt")
    assert result["models"]["rt_modes"]["K"] == 25 and result["models"]["rt"]["K"] == 1
    assert len(result["models"]["rt"]["sha256"]) == 64
    assert result["seeds"]["training"] == {"rt": 0, "rt_modes": 1, "lstm": 2}
    png = study[1].with_suffix(".png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_best_of_modes_is_no_worse_than_most_likely_of_the_same_model(study):
    result, _ = study
    best = {r["id"]: r["ours"] for r in result["rows"]}["rt_best_of_modes"]
    for name, per_proto in result["evaluations"].items():
        ml = per_proto["t8"]["models"]["rt_modes"]["most_likely"]
        assert best[name]["t8"]["ade_mm"] <= ml["ade_mm"]
        assert best[name]["t8"]["fde_mm"] <= ml["fde_mm"]


def test_numbers_equal_rtctl_evaluate_for_the_same_models(study, inputs):
    result, _ = study
    _, opts = inputs
    ours = {r["id"]: r["ours"]["test"]["t8"] for r in result["rows"]}
    ref = evaluate([opts["--rt"], opts["--lstm"]], opts["--data"])["protocols"]["t8"]
    rt, lstm = ref["models"][opts["--rt"]], ref["models"][opts["--lstm"]]
    assert ours["rt_most_likely"] == rt["most_likely"]
    assert ours["rt_best_of_samples"] == rt["best_of_20_samples"]
    assert ours["lstm_most_likely"] == lstm["most_likely"]
    assert ours["constant_velocity"] == ref["baselines"]["constant_velocity"]
    assert ours["zero_velocity"] == ref["baselines"]["zero_velocity"]


def paper_table(tex: str) -> dict[str, list[float | None]]:
    """Rows of the tabular holding ``\\label{tab:simulation}``: method -> 4 numbers or None."""
    block = next(t for t in tex.split("\\begin{table}") if "\\label{tab:simulation}" in t)
    rows = {}
    for line in block.splitlines():
        cells = [c.strip().rstrip("\\").strip() for c in line.split("&")]
        if len(cells) == 5 and re.fullmatch(r"[\d.]+", cells[-1]):
            method = re.sub(r"\\cite\{[^}]*\}", "", cells[0]).strip()
            rows[method] = [None if c == "-" else float(c) for c in cells[1:]]
    return rows


@pytest.mark.skipif(not PAPER.is_file(), reason="shared/paper not beside the checkout")
def test_paper_numbers_are_the_tex_table(study):
    result, md = study
    tex = paper_table(PAPER.read_text())
    assert set(tex) == {"Vanilla LSTM", "Robot Trajectron"}
    for method, (b_ade, b_fde, m_ade, m_fde) in tex.items():
        cols = result["paper"]["table"][method]
        assert cols["Most likely"] == {"ade_mm": m_ade, "fde_mm": m_fde}
        assert cols["Best-of-20"] == (None if b_ade is None else {"ade_mm": b_ade, "fde_mm": b_fde})
    paper = {r["id"]: r["paper"] for r in result["rows"]}
    assert (paper["rt_most_likely"]["ade_mm"], paper["rt_most_likely"]["fde_mm"]) == (
        30.58,
        49.94,
    )
    assert paper["lstm_most_likely"]["ade_mm"] == 136.95
    assert paper["constant_velocity"] is None and paper["zero_velocity"] is None
    text = md.read_text()
    assert "| RT most likely | 30.58 / 49.94 |" in text
    assert "| zero velocity | — |" in text
    assert "| RT best-of-25 modes | 17.82 / 26.97 ¹ |" in text


def test_markdown_has_a_line_per_row_and_the_discussion(study):
    result, md = study
    text = md.read_text()
    for row in result["rows"]:
        assert f"| {row['label']} |" in text
    assert "constant velocity" in text.rstrip().split("\n")[-1]  # the closing sentences


@pytest.mark.parametrize(
    ("option", "error", "kind"),
    [
        ("rt", "missing.pt", ConfigError),
        ("lstm", "missing.pt", ConfigError),
        ("rt_modes", "missing-run", ConfigError),
        ("data", "missing-dir", DataError),
        ("reference", "missing.npz", DataError),
    ],
)
def test_missing_input_names_path_and_option(inputs, tmp_path, option, error, kind):
    _, opts = inputs
    bad = str(tmp_path / error)
    flag = "--" + option.replace("_", "-")
    with pytest.raises(kind, match=re.escape(flag)) as exc:
        cli.main([*argv(opts, **{option: bad}), "--quick", "--quiet", "--out", str(tmp_path)])
    assert error in str(exc.value) and "\n" not in str(exc.value)
    assert not (tmp_path / "study_accuracy.json").exists()


def test_single_mode_model_is_refused_for_the_modes_row(inputs, tmp_path):
    _, opts = inputs
    with pytest.raises(ConfigError, match="K > 1"):
        cli.main([*argv(opts, rt_modes=opts["--rt"]), "--quick", "--out", str(tmp_path)])
    with pytest.raises(ConfigError, match="--lstm expects 'lstm'"):
        cli.main([*argv(opts, lstm=opts["--rt"]), "--quick", "--out", str(tmp_path)])


def test_cli_prints_a_one_line_error(inputs, tmp_path, capsys):
    from rtctl.cli import main

    _, opts = inputs
    args = argv(opts, rt=str(tmp_path / "nope.pt"))
    assert main(["study", "accuracy", *args, "--quick", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("rtctl: error: ") and "nope.pt" in err and "--rt" in err
    assert len(err.splitlines()) == 1


def test_help_names_every_option(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    out = capsys.readouterr().out
    assert out.startswith("usage: rtctl study accuracy")
    for opt in ("--data", "--reference", "--rt", "--rt-modes", "--lstm", "--samples", "--quick"):
        assert opt in out
