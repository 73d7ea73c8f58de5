"""The deploy side must never pull in torch or pybullet."""

import subprocess
import sys


def test_rtctl_does_not_import_torch_or_pybullet():
    code = (
        "import sys, rtctl, rtctl.kinematics, rtctl.data, rtctl.limits, rtctl.cli, rtctl.progress\n"
        "import rtctl.predictor, rtctl.goals, rtctl.assist, rtctl.intent, rtctl.controller\n"
        "from rtctl import Controller, ControllerConfig\n"
        "Controller(ControllerConfig(mode='teleop'))\n"
        "Controller(ControllerConfig(mode='maxent', goals=((0.5, 0.0, 0.03),)))\n"
        "bad = [m for m in ('torch', 'pybullet', 'hil', 'export') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_importing_rtctl_does_no_work():
    code = (
        "import sys, rtctl\n"
        "heavy = [m for m in ('pinocchio', 'onnxruntime', 'onnx') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
