"""Static type checkers see the public names of ``hammerstudy`` (lazily imported at run
time) with their real signatures: mypy accepts correct use and reports a wrong one."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

pytest.importorskip("mypy")

USE = textwrap.dedent('''
    import hammerstudy as hs

    result = hs.simulate({"tool.speed_bpm": 2600.0, "hav": "iso10068_4dof"})
    value: float = result.metrics["handle_acc_hw_rms_m_s2"]
    case: hs.Case = hs.default_case(["tool.speed_bpm=2000"])
    tool: hs.ToolParameters = case.tool
    again: hs.SimulationResult = hs.simulate_case(case.with_values({"tool.mass_body_kg": 4.0}))
    orbit: hs.SimulationResult = hs.periodic_orbit(["sim.steady=window"])
    label: str = again.orbit
    model = hs.hand_arm_model("adewusi_6dof_p75", glove="dong_air_bladder")
    frequencies = model.natural_frequencies_hz()
    wrong: int = hs.simulate  # the one error mypy must report
''')


@pytest.mark.slow
def test_mypy_sees_the_public_api(tmp_path):
    path = tmp_path / "use.py"
    path.write_text(USE)
    done = subprocess.run([sys.executable, "-m", "mypy", "--follow-imports=silent",
                           "--ignore-missing-imports", "--no-incremental", str(path)],
                          capture_output=True, text=True, timeout=300)
    errors = [line for line in done.stdout.splitlines() if ": error:" in line]
    assert len(errors) == 1, done.stdout
    assert "use.py:13" in errors[0] and "Callable" in errors[0], errors
