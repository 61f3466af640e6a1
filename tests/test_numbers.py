"""The measured numbers of the docs are written by ``scripts/write_numbers.py``:
every marked block belongs to the script, and each block's renderer, fed the outputs of tiny
real runs of the same commands, writes a table of the shape the document has (so the script
and the documents cannot drift apart in shape)."""

from __future__ import annotations

import dataclasses
import importlib.util
import re
import sys
from collections import Counter
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load_script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("write_numbers", ROOT / "scripts" / "write_numbers.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["write_numbers"] = module  # dataclasses resolve their module by name
    spec.loader.exec_module(module)
    return module


numbers = _load_script()


def _documents() -> dict[str, str]:
    return {path.relative_to(ROOT).as_posix(): path.read_text(encoding="utf-8") for path in numbers.DOCUMENTS}


def _inner(document: str, name: str) -> str:
    return next(m.group(2) for m in numbers.BLOCK.finditer(document) if m.group(1) == name)


def _first_paragraph(text: str) -> str:
    return " ".join(text.split("\n\n")[0].split())


def _table_head(text: str) -> str | None:
    return next((line for line in text.splitlines() if line.startswith("|")), None)


def test_every_block_is_registered_closed_and_appears_exactly_once() -> None:
    seen: Counter[str] = Counter()
    for name, text in _documents().items():
        opened = numbers.blocks_in(text)
        closings = [m.group(2) for m in numbers.OPENING.finditer(text) if m.group(1)]
        closed = [m.group(1) for m in numbers.BLOCK.finditer(text)]
        assert closed == opened, f"{name}: a block is not closed (or closed out of order)"
        assert sorted(closings) == sorted(opened), f"{name}: a closing marker has no opening one"
        for block in opened:
            assert block in numbers.BLOCKS, f"{name}: block {block} is not registered in scripts/write_numbers.py"
            assert numbers.BLOCKS[block].document == name, f"block {block} sits in {name}, registered elsewhere"
        seen.update(opened)
    assert seen == Counter(dict.fromkeys(numbers.BLOCKS, 1))


def test_each_block_names_the_commands_that_wrote_it_on_its_first_line() -> None:
    documents = _documents()
    for name, block in numbers.BLOCKS.items():
        assert _first_paragraph(_inner(documents[block.document], name)) == numbers.source_line(block), (
            f"block {name}: rerun scripts/write_numbers.py")


def test_a_missing_output_fails_in_one_sentence_and_changes_no_document(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = _documents()
    assert numbers.main(["--reuse", str(tmp_path), "--only", "tune-example"]) == 1
    message = capsys.readouterr().err.strip().splitlines()
    assert len(message) == 1 and "tune1" in message[0]
    assert _documents() == before


def _tiny_spec(source: str, target: Path, changes: dict[str, str]) -> Path:
    text = (ROOT / source).read_text(encoding="utf-8")
    for old, new in changes.items():
        assert old in text, f"{source} no longer has {old!r}"
        text = text.replace(old, new)
    target.write_text(text, encoding="utf-8")
    return target


@pytest.fixture(scope="module")
def tiny_work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The outputs of every run the blocks read, from tiny budgets and short horizons."""
    import edmsim
    from edmsim.studies.compare import run_compare

    work = tmp_path_factory.mktemp("numbers")
    specs = tmp_path_factory.mktemp("specs")
    tune = _tiny_spec("examples/tune_pid_edm.toml", specs / "tune.toml",
                      {"generations = 15": "generations = 2", "population = 6": "population = 2",
                       "robust_samples = 4": "robust_samples = 2"})
    narrow = _tiny_spec(numbers.FINDINGS_SPEC, specs / "narrow.toml",
                        {"generations = 12": "generations = 1", "population = 5": "population = 2"})
    wide = _tiny_spec(numbers.FINDINGS_WIDE_SPEC, specs / "wide.toml",
                      {"generations = 8": "generations = 1", "population = 4": "population = 2"})
    for name, args in (("tune1", ["tune", str(tune)]), ("findings1", ["fit", str(narrow)]),
                       ("findings2", ["fit", str(wide)])):
        run = dataclasses.replace(numbers.RUNS[name], commands=lambda w, a=args, n=name: [[*a, "--out", str(w / n)]])
        numbers.execute(run, work)
    short = edmsim.lee2016().with_values({"experiment.servo_duration_s": 0.05, "experiment.edm_duration_s": 0.05})
    for name, seed in (("compare1", 0), ("compare2", 3)):
        numbers.timed(work, name, lambda n=name, s=seed: run_compare(
            short, work / n, "tiny", generations=1, population=2, seeds=2, plants=3, seed=s,
            horizons_s={"servo": 0.05, "edm": 0.05}, progress=False), numbers.RUNS[name].shown)
    for name in ("preset_edm", "f6_cases", "stuck"):
        numbers.execute(numbers.RUNS[name], work)
    return work


@pytest.mark.parametrize("name", sorted(numbers.BLOCKS))
def test_block_renders_the_shape_its_document_has_from_real_outputs(tiny_work: Path, name: str) -> None:
    block = numbers.BLOCKS[name]
    rendered = numbers.render_block(name, tiny_work)
    in_document = _inner(_documents()[block.document], name)
    assert _first_paragraph(rendered) == numbers.source_line(block)
    assert not re.search(r"\bnan\b", rendered, re.IGNORECASE), "a number is missing"
    assert _table_head(rendered) == _table_head(in_document)
    lengths = {line.count("|") for line in rendered.splitlines() if line.startswith("|")}
    assert len(lengths) <= 1, "the table's rows do not all have the header's columns"
