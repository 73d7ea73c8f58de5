"""The embedding examples run (pure kinematics, a second of motion each)."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", ["fixed_rate_loop", "ros2_control_adapter", "libfranka_callback"])
def test_example_runs(name, rt_onnx):
    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / f"{name}.py"),
            "--seconds",
            "1",
            "--model",
            str(rt_onnx),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr
    assert "grasp point" in r.stdout
