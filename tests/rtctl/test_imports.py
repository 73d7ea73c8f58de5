"""The deploy side must never pull in torch or pybullet."""

import subprocess
import sys


def test_rtctl_does_not_import_torch_or_pybullet():
    code = (
        "import sys, rtctl, rtctl.kinematics, rtctl.data, rtctl.limits, rtctl.cli, rtctl.progress\n"
        "from rtctl.kinematics import PandaKinematics\n"
        "PandaKinematics()\n"
        "bad = [m for m in ('torch', 'pybullet', 'hil', 'export') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
