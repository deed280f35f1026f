"""The layers know only the layers below them: importing the physics, the kernel or the
metrics loads neither Hydra/OmegaConf nor pandas; the study layer loads no Hydra."""

from __future__ import annotations

import subprocess
import sys

import pytest

LAYERS = {
    "hammerstudy.models.hand_arm": ("hydra", "omegaconf", "pandas", "numba"),
    "hammerstudy.models.hammer": ("hydra", "omegaconf", "pandas", "numba"),
    "hammerstudy.models.contact": ("hydra", "omegaconf", "pandas", "numba"),
    "hammerstudy.kernel.hammer": ("hydra", "omegaconf", "pandas"),
    "hammerstudy.metrics": ("hydra", "omegaconf", "pandas", "numba"),
    "hammerstudy.study.simulate": ("hydra", "omegaconf"),
    "hammerstudy.study.store": ("hydra", "omegaconf"),
    "hammerstudy.study.design": ("hydra", "omegaconf"),
    "hammerstudy.study.runner": ("hydra", "omegaconf"),
    "hammerstudy.study.sensitivity": ("hydra", "omegaconf"),
    "hammerstudy.study.report": ("hydra", "omegaconf"),
    "hammerstudy.study.thesis": ("hydra", "omegaconf"),
    "hammerstudy.study.rerun_log": ("hydra", "omegaconf"),
    "hammerstudy.study.hand_arm_report": ("hydra", "omegaconf"),
}


@pytest.mark.parametrize(("module", "forbidden"), LAYERS.items(), ids=list(LAYERS))
def test_layer_imports_nothing_above_it(module, forbidden):
    code = (
        f"import sys, {module}\n"
        f"print(' '.join(m for m in {forbidden!r} if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=True)
    assert done.stdout.strip() == "", f"{module} imports {done.stdout.strip()}"
