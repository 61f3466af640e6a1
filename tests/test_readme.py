"""The README's "first simulation in Python" example runs as written."""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib

README = Path(__file__).resolve().parents[1] / "README.md"


def test_first_simulation_example_in_the_readme_runs() -> None:
    text = README.read_text(encoding="utf-8")
    section = text.split("## First simulation in Python", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S)
    assert code is not None, "the README lost its Python example"
    matplotlib.use("Agg")
    namespace: dict[str, object] = {}
    exec(compile(code.group(1), "README.md", "exec"), namespace)  # noqa: S102 - our own README
    result = namespace["result"]
    gap = result["gap_m"]  # type: ignore[index]
    assert gap[0] == 280e-6 and 0.0 < gap[-1] < 280e-6  # the electrode moved towards the workpiece
