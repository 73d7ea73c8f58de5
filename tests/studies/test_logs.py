"""The measurement logs under results/ that the studies read: they load, they hold what the
report prints, and a missing or broken one is a one-line error naming the file."""

import pytest

from rtctl.errors import DataError
from studies import logs
from studies.shared_autonomy import report, settings


def test_shared_autonomy_calibration_log_loads_with_the_calibration_seeds():
    log = settings.calibration_log()
    assert log["seeds"] == list(range(settings.CAL_SEED0, settings.CAL_SEED0 + 10))
    assert log["rounds"] == 1
    measured = log["measured"]
    assert measured["before (spec's proposals, draw_uncalibrated)"] == 1.585
    assert all(isinstance(v, float) for v in measured.values())


def test_shared_autonomy_tuning_log_loads_and_renders_as_the_report_table():
    log = settings.tuning_log()
    assert log["seeds"] == list(range(settings.TUNE_SEED0, settings.TUNE_SEED0 + 10))
    assert log["columns"] == ["time_s", "inputs", "path_m", "success_rate"]
    rows = [*log["baselines"].values(), *log["rt"].values()]
    assert rows and all(len(r) == len(log["columns"]) for r in rows)
    lines = report.tuning_lines(log)
    assert "| teleop | 6.83 | 65.2 | 2.435 | 100 % |" in lines
    assert sum(line.startswith("| rt: ") for line in lines) == len(log["rt"])
    assert all(isinstance(f, str) for f in log["findings"])


def test_a_missing_log_is_a_one_line_error_naming_the_file(tmp_path):
    with pytest.raises(DataError) as exc:
        logs.load("shared_autonomy_tuning_log.json", tmp_path)
    msg = str(exc.value)
    assert str(tmp_path / "shared_autonomy_tuning_log.json") in msg
    assert "no such measurement log" in msg and "\n" not in msg


@pytest.mark.parametrize(("text", "problem"), [("{", "not valid JSON"), ("[1]", "JSON object")])
def test_a_broken_log_is_a_one_line_error_naming_the_file(tmp_path, text, problem):
    (tmp_path / "log.json").write_text(text)
    with pytest.raises(DataError, match=problem) as exc:
        logs.load("log.json", tmp_path)
    assert "log.json" in str(exc.value) and "\n" not in str(exc.value)


def test_the_study_refuses_to_start_without_its_logs(tmp_path, monkeypatch, capsys):
    """A missing log stops the study before any HIL run, with the CLI's one-line error."""
    from rtctl.cli import main

    monkeypatch.setattr(logs, "RESULTS", tmp_path)
    model = tmp_path / "m.onnx"
    model.write_bytes(b"")
    assert main(["study", "shared-autonomy", "--model", str(model), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("rtctl: error: ") and len(err.splitlines()) == 1
    assert "shared_autonomy_calibration_log.json" in err
    assert not (tmp_path / "study_shared_autonomy.json").exists()
