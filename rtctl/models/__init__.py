"""The shipped RT graphs, installed with the package, and how a model is named.

Three exported graphs ship as package data, so an installed rtctl has a model wherever it runs:

================  =========================================================================
name              what it is
================  =========================================================================
``rt-operators``  the default: RT trained on operator-driven and MMC reaching data; reads the
                  operator's input and the cubes; carries the physics anchor
``rt-traj100k``   the paper's setting: RT trained on MMC reaching data alone (Table I,
                  ``ControllerConfig.paper()``)
``rt-obstacles``  ``rt-operators`` grown on operator data with obstacles too (the
                  ``obstacles`` scene family: a board across the way), with its own anchor;
                  what the benchmark's obstacle tables run (docs/obstacles.md)
================  =========================================================================

Everywhere rtctl takes a model (``ControllerConfig(model=...)``, ``Predictor(...)``, the
commands' ``--model``) it takes either a path to an ``.onnx`` file or one of these names
(``"rt-operators"`` or ``"rt-operators.onnx"``), from any working directory. A path that
exists wins over a name. The trained checkpoints they were exported from, and their training
records, are in the repository's ``models/NAME/`` (not installed).
"""

from __future__ import annotations

from pathlib import Path

from rtctl.errors import ConfigError

#: The names of the shipped graphs, the default first.
SHIPPED: tuple[str, ...] = ("rt-operators", "rt-traj100k", "rt-obstacles")
#: The model ``ControllerConfig`` and the commands use when none is named.
DEFAULT = SHIPPED[0]


def shipped_path(name: str) -> Path:
    """The installed file of the shipped graph ``name`` (one of :data:`SHIPPED`)."""
    if name not in SHIPPED:
        raise ConfigError(f"model {name!r}: not a shipped model; expected one of {SHIPPED}")
    return Path(__file__).resolve().parent / f"{name}.onnx"


def is_graph(model: str | Path) -> bool:
    """Whether ``model`` names an exported graph: an ``.onnx`` path or a shipped model's name
    (not a file of that name, which is a checkpoint or anything else)."""
    return str(model).endswith(".onnx") or (not Path(model).is_file() and str(model) in SHIPPED)


def resolve_model(model: str | Path) -> Path:
    """The ``.onnx`` file ``model`` names: the path itself where that file exists, else the
    shipped graph of that name (with or without ``.onnx``).

    Raises:
        ConfigError: neither a file nor a shipped name; the message names the value and the
            shipped names.
    """
    path = Path(model)
    if path.is_file():
        return path
    name = path.name[: -len(".onnx")] if path.name.endswith(".onnx") else path.name
    if str(path.parent) == "." and name in SHIPPED:
        return shipped_path(name)
    raise ConfigError(
        f"model {str(model)!r}: no such file, and not a shipped model name; expected a path to "
        f"an .onnx file or one of {', '.join(SHIPPED)}"
    )
