"""The documentation site (docs/): its generated pages follow the code, and it builds
offline with warnings as errors, the tutorials executed, without writing into the repository.

The build takes a few minutes (marker ``docs``; leave it out with ``-m "not docs"``)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "_ext"))

import edmsim_docs  # noqa: E402 - the extension lives beside the pages, not in the package

TUTORIALS = sorted((DOCS / "tutorials").glob("*.md"))


def test_the_servo_drive_reads_the_plant_and_nothing_of_the_process() -> None:
    paths = edmsim_docs.readers()["edmsim.components.servo_drive"]
    assert {"motor.armature_resistance_ohm", "friction.coulomb_torque_nm", "backlash.half_width_rad",
            "drivetrain.lead_m", "experiment.initial_electrode_position_m"} <= set(paths)
    assert not [p for p in paths if p.startswith(("process.", "controller.", "solver."))]


def test_a_parameter_read_through_a_derived_value_is_found() -> None:
    """The gap sensor packs V_ref, eq. (7) at t_d,ref: the ignition delay and the pulse times
    are found through it, though no slot is named after them."""
    paths = set(edmsim_docs.readers()["edmsim.components.gap_sensor"])
    assert {"process.reference_ignition_delay_s", "process.pulse_on_time_s", "process.control_gain_m_per_v"} <= paths


def test_every_parameter_is_read_by_a_component_or_sets_up_the_run() -> None:
    """No dead parameter: what no component reads is a duration, the solver's, or
    ``process.model``, ``friction.kind`` and ``backlash.kind``, which choose the process
    component, the friction law and the gear contact law themselves."""
    read = {path for paths in edmsim_docs.readers().values() for path in paths}
    fields = {path for module in edmsim_docs.component_modules().values()
              for path, _ in edmsim_docs.field_paths(edmsim_docs.preset_for(module))}
    unread = fields - read
    assert unread == {"experiment.open_loop_duration_s", "experiment.servo_duration_s", "experiment.edm_duration_s",
                      "process.model", "friction.kind", "backlash.kind"} | {
        p for p in fields if p.startswith("solver.")}


def test_every_component_module_has_its_page() -> None:
    pages = {p.read_text(encoding="utf-8") for p in (DOCS / "components").glob("*.rst")}
    for name in edmsim_docs.component_modules():
        assert any(f".. edmsim-component:: {name}\n" in page for page in pages), name


def _tree(root: Path) -> set[Path]:
    return {p.relative_to(root) for p in root.rglob("*") if "__pycache__" not in p.parts and ".git" not in p.parts}


@pytest.mark.docs
def test_the_documentation_builds_offline_with_warnings_as_errors(tmp_path: Path) -> None:
    before = _tree(ROOT)
    out = tmp_path / "html"
    build = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(DOCS), str(out)],
        capture_output=True, text=True, timeout=1800, cwd=tmp_path,
    )
    warnings = [line for line in build.stderr.splitlines() if "WARNING" in line or "ERROR" in line]
    assert build.returncode == 0, "\n".join(warnings) or build.stderr[-4000:]
    assert _tree(ROOT) == before, "the build wrote into the repository"
    for tutorial in TUTORIALS:  # executed: each page shows its figures
        page = (out / "tutorials" / f"{tutorial.stem}.html").read_text(encoding="utf-8")
        assert re.search(r'<img [^>]*src="[^"]*\.png"', page), f"{tutorial.name} shows no figure"
        assert "Traceback" not in page
    servo = (out / "components" / "servo_drive.html").read_text(encoding="utf-8")
    assert "motor.armature_resistance_ohm" in servo and "stribeck" in servo
    cli = (out / "cli.html").read_text(encoding="utf-8")
    assert all(command in cli for command in ("simulate", "reproduce", "sweep", "tune", "compare"))
