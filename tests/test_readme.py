"""Every Python example in the README runs as written, in order, in one namespace; so does
every Python example of each user-guide page (``docs/guide/``), after the README's first."""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib
import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
GUIDE = sorted((ROOT / "docs" / "guide").glob("*.md"))


def _python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(encoding="utf-8"), re.S)


def _run(blocks: list[str], where: str, namespace: dict[str, object]) -> None:
    matplotlib.use("Agg")
    for k, code in enumerate(blocks):
        exec(compile(code, f"{where}, Python example {k + 1}", "exec"), namespace)  # our own documents


def test_every_python_example_in_the_readme_runs() -> None:
    text = README.read_text(encoding="utf-8")
    blocks = _python_blocks(README)
    assert len(blocks) >= 2, "the README lost its Python examples"
    assert "## First simulation in Python" in text.split(blocks[0])[0]
    namespace: dict[str, object] = {}
    _run(blocks, "README.md", namespace)
    result = namespace["result"]
    gap = result["gap_m"]  # type: ignore[index]
    assert gap[0] == 280e-6 and 0.0 < gap[-1] < 280e-6  # the electrode moved towards the workpiece
    figure = namespace["figure"]
    assert len(figure.axes) >= 1 and hasattr(figure, "savefig")  # type: ignore[attr-defined]


@pytest.mark.parametrize("page", [p for p in GUIDE if _python_blocks(p)], ids=lambda p: p.name)
def test_every_python_example_of_a_guide_page_runs(page: Path) -> None:
    namespace: dict[str, object] = {}
    _run(_python_blocks(README)[:1], "README.md", namespace)  # params and result, as the pages assume
    _run(_python_blocks(page), page.relative_to(ROOT).as_posix(), namespace)
