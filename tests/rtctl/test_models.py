"""The shipped graphs resolve by name from any working directory; a path wins over a name."""

import shutil

import pytest

from rtctl import ConfigError, Controller, ControllerConfig, Predictor
from rtctl.models import DEFAULT, SHIPPED, resolve_model, shipped_path


def test_every_shipped_name_is_a_file_in_the_package():
    for name in SHIPPED:
        assert shipped_path(name).is_file() and shipped_path(name).parent.name == "models"
    assert DEFAULT == "rt-operators"


def test_a_name_resolves_from_another_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert resolve_model("rt-operators") == shipped_path("rt-operators")
    assert resolve_model("rt-traj100k.onnx") == shipped_path("rt-traj100k")
    assert Predictor("rt-operators").path == shipped_path("rt-operators")
    ctl = Controller(ControllerConfig(model="rt-operators", goals=((0.5, 0.0, 0.03),)))
    ctl.close()


def test_a_file_of_that_name_wins_over_the_shipped_one(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shutil.copy(shipped_path("rt-traj100k"), tmp_path / "rt-operators.onnx")
    assert resolve_model("rt-operators.onnx") == tmp_path.joinpath("rt-operators.onnx").relative_to(
        tmp_path
    )


@pytest.mark.parametrize("bad", ["rt-nothing", "models/rt-operators.onnx", "sub/rt-traj100k"])
def test_an_unknown_name_or_a_missing_path_is_refused_naming_it_and_the_shipped_names(bad):
    with pytest.raises(ConfigError) as err:
        resolve_model(bad)
    assert repr(bad) in str(err.value) and all(n in str(err.value) for n in SHIPPED)
    with pytest.raises(ConfigError, match="ControllerConfig.model"):
        ControllerConfig(model=bad, goals=((0.5, 0.0, 0.03),))
