"""A fresh venv with only the core install (no torch, no pybullet) predicts with the shipped model.

This builds a real virtual environment and pip-installs the project without extras (~40 s with
a warm pip cache; needs the package index, as the set-up does)."""

import subprocess
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "models" / "rt-traj100k.onnx"


@pytest.mark.slow
@pytest.mark.network
@pytest.mark.skipif(not SHIPPED.is_file(), reason="needs the shipped model")
def test_core_install_imports_rtctl_and_predicts(tmp_path):
    env = tmp_path / "core"
    venv.create(env, with_pip=True)
    py = env / "bin" / "python"
    subprocess.run([py, "-m", "pip", "install", "-q", str(ROOT)], check=True)
    code = f"""
import sys
import numpy as np
from rtctl import Controller, ControllerConfig, Predictor
p = Predictor({str(SHIPPED)!r})
out = p.predict(np.cumsum(np.full((10, 3), 0.01), 0) + [0.3, 0.0, 0.4])
assert out.most_likely.shape == (12, 3) and np.isfinite(out.most_likely).all()
Controller(ControllerConfig(model={str(SHIPPED)!r}, goals=((0.5, 0.0, 0.03),)))
for m in ('torch', 'pybullet'):
    try:
        __import__(m)
        raise SystemExit(m + ' is installed in the core venv')
    except ImportError:
        pass
print('core ok')
"""
    r = subprocess.run([py, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0 and "core ok" in r.stdout, r.stdout + r.stderr
