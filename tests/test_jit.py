"""numba's cache goes stale with any source the compiled code is made of, not only the function's own file."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import adrc_mj
from adrc_mj.core.metrics import ARCSEC

# the engine's compiled read-out multiplies by core/metrics.py's ARCSEC: a constant of another module
READ_ARCSEC = """
import numpy as np
from adrc_mj.mount import engine
S = np.zeros((1, engine.NS))
S[0, engine.S_SUM_E] = S[0, engine.S_N_COST] = S[0, engine.S_K] = 1.0
out = np.empty((len(engine.READOUT), 1))
engine._readout(S, 1e-3, out)
print(out[engine.READOUT.index("J_e_arcsec"), 0] / out[engine.READOUT.index("J_e"), 0])
"""


def _run(root: Path) -> float:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"} | {"PYTHONPATH": str(root)}
    proc = subprocess.run([sys.executable, "-c", READ_ARCSEC], cwd=root, env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    return float(proc.stdout)


@pytest.mark.slow
def test_an_edit_to_a_module_the_compiled_code_reads_recompiles_it(tmp_path):
    package = tmp_path / "adrc_mj"
    shutil.copytree(Path(adrc_mj.__file__).parent, package, ignore=shutil.ignore_patterns("__pycache__"))
    assert _run(tmp_path) == ARCSEC  # compiled, and cached in the copy's __pycache__
    assert list(package.glob("mount/__pycache__/engine._readout*.nbi"))
    metrics = package / "core" / "metrics.py"
    metrics.write_text(metrics.read_text().replace("ARCSEC = 180.0 / np.pi * 3600.0", "ARCSEC = 2.0"))
    assert _run(tmp_path) == 2.0  # engine.py itself is unchanged: numba alone would load the stale code
