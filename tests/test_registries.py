"""The registries of plug-ins (controller kinds, process models) are the one list that the
parameter blocks, the compositions and the CLI read: a registered name is accepted and
composed everywhere, an unregistered one is refused in one sentence listing the registry."""

from __future__ import annotations

import re
import types

import pytest
from click.testing import CliRunner

from edmsim import ParameterError, SystemParams
from edmsim.cli import main
from edmsim.components.base import registry
from edmsim.components.controllers import CONTROLLERS
from edmsim.components.process import PROCESS_MODELS
from edmsim.simulation.experiments import EXPERIMENTS
from edmsim.simulation.stepping import stepping_system


@pytest.mark.parametrize("kind", list(CONTROLLERS))
def test_a_controller_kind_is_the_only_value_its_block_accepts(kind: str) -> None:
    block = CONTROLLERS[kind].Params
    assert block().kind == kind
    other = next(k for k in CONTROLLERS if k != kind)
    with pytest.raises(ParameterError, match=re.escape(f"controller.kind = {other!r} is not allowed")):
        block(kind=other)


@pytest.mark.parametrize("kind", list(CONTROLLERS))
def test_every_controller_kind_is_composed_into_the_closed_loops(kind: str) -> None:
    for experiment in ("servo", "edm"):
        assert CONTROLLERS[kind].COMPONENT in EXPERIMENTS[experiment].components(kind)


@pytest.mark.parametrize("model", list(PROCESS_MODELS))
def test_every_process_model_is_accepted_and_composed_into_the_edm_loop(preset: SystemParams, model: str) -> None:
    assert preset.with_values({"process.model": model}).process.model == model
    assert PROCESS_MODELS[model].COMPONENT in EXPERIMENTS["edm"].components(process=model)


def test_an_unknown_process_model_is_refused_listing_the_registry(preset: SystemParams) -> None:
    allowed = f"choose one of {', '.join(map(repr, PROCESS_MODELS))}."
    with pytest.raises(ParameterError, match=re.escape(f"process.model = 'spark' is not allowed: {allowed}")):
        preset.with_values({"process.model": "spark"})
    with pytest.raises(ParameterError, match=re.escape(f"process = 'spark' is not allowed for stepping: {allowed}")):
        stepping_system("edm", "spark")


def test_the_cli_choices_are_the_registries() -> None:
    kinds = CliRunner().invoke(main, ["params", "--kind", "nope"])
    assert kinds.exit_code == 2 and all(repr(kind) in kinds.output for kind in CONTROLLERS)
    models = CliRunner().invoke(main, ["machine", "--depth", "1e-6", "--process", "nope"])
    assert models.exit_code == 2 and all(repr(model) in models.output for model in PROCESS_MODELS)


def test_a_registry_refuses_two_modules_of_one_kind_and_a_module_without_kind() -> None:
    first, second, bare = types.ModuleType("first"), types.ModuleType("second"), types.ModuleType("bare")
    first.KIND = second.KIND = "same"  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match="'first' and 'second' both declare KIND = 'same'"):
        registry(first, second)
    with pytest.raises(ValueError, match="'bare' declares no KIND"):
        registry(bare)
