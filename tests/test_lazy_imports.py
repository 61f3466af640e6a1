"""What the quick commands import: ``import edmsim``, ``edmsim --help`` and ``edmsim params``
load no compiler (numba) and none of the numeric or data stacks (SciPy, matplotlib, pandas,
xarray, Dask), each in a fresh process; and the compiled functions still run once numba is
needed. A correctness test of the import graph, not a speed bound."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

HEAVY = ("numba", "llvmlite", "scipy", "matplotlib", "pandas", "xarray", "dask", "control", "pyarrow")

_CHILD = """
import json, sys
{body}
print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({heavy!r}))), file=sys.stderr)
"""


def _heavy_modules_after(body: str) -> list[str]:
    """The heavy top-level packages loaded by ``body`` in a fresh interpreter."""
    src = str(Path(__file__).resolve().parents[1] / "src")
    env = dict(os.environ, PYTHONPATH=src + os.pathsep + os.environ.get("PYTHONPATH", ""), MPLBACKEND="Agg")
    done = subprocess.run([sys.executable, "-c", _CHILD.format(body=body, heavy=HEAVY)], env=env, text=True,
                          capture_output=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return list(json.loads(done.stderr.strip().splitlines()[-1]))


@pytest.mark.parametrize("body", [
    "import edmsim",
    "import edmsim.cli",
    "from edmsim.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass",
    "from edmsim.cli import main\ntry:\n    main(['params'])\nexcept SystemExit:\n    pass",
    "from edmsim.cli import main\ntry:\n    main(['params', '--explain', 'process'])\nexcept SystemExit:\n    pass",
], ids=["import edmsim", "import edmsim.cli", "edmsim --help", "edmsim params", "edmsim params --explain"])
def test_quick_commands_load_no_compiler_and_no_data_stack(body: str) -> None:
    assert _heavy_modules_after(body) == []


def test_a_compiled_function_called_first_from_python_loads_numba_and_gives_the_compiled_result() -> None:
    """The first call of a compiled function made before numba was loaded compiles it (eq. (6)
    at the paper's reference gap gives t_d = 2.0 us), and its name now holds the dispatcher."""
    body = (
        "from edmsim.components.process import equations as e\n"
        "before = type(e.ignition_delay_s).__name__\n"
        "td = e.ignition_delay_s(21.13e-6, 1.04e25, 6.57)\n"
        "assert abs(td - 2.0e-6) < 0.01e-6, td\n"
        "assert before == 'Deferred' and type(e.ignition_delay_s).__name__ == 'CPUDispatcher', "
        "(before, type(e.ignition_delay_s))"
    )
    assert "numba" in _heavy_modules_after(body)
