"""The ``edmsim`` command line: ``params``, ``simulate``, ``reproduce``, ``sweep``, ``tune``,
``fit``, ``compare``, ``benchmark``, ``app``, ``export-fmu``, ``pulse``, ``machine`` and ``cache``.

Every bad input (unknown preset, bad config file, unknown experiment or model) ends in one
sentence on stderr, ``Error: ...``, and a non-zero exit status, never a traceback.

The group and its error handling are here; the commands live by job in :mod:`.run` (running
the model), :mod:`.studies` (sweeps, tuning, fitting, comparisons) and :mod:`.tools`
(parameters, the app, the FMU export, the cache), their shared options in :mod:`.common`.
"""

from __future__ import annotations

import warnings
from typing import Any

import click

from edmsim.cli import run, studies, tools
from edmsim.compiler.cache_folder import CacheWarning
from edmsim.errors import ParameterError, PlausibilityWarning, SimulationError

__all__ = ["main"]


class _Group(click.Group):
    """Turns every error into one sentence on stderr at the boundary (no usage block, no traceback)."""

    def invoke(self, ctx: click.Context) -> Any:
        try:
            with warnings.catch_warnings():  # restores showwarning when the command ends
                warnings.showwarning = _show_warning
                return super().invoke(ctx)
        except click.UsageError as err:
            err.ctx = None  # print only "Error: ...", keep the usage exit status 2
            raise
        except (ParameterError, SimulationError) as err:
            raise click.ClickException(str(err)) from None
        except (FileExistsError, NotADirectoryError) as err:
            raise click.ClickException(f"cannot write into {err.filename}: it exists and is not a folder.") from None
        except OSError as err:
            raise click.ClickException(f"cannot write {err.filename or 'the output'}: {err.strerror}.") from None


def _show_warning(
    message: Warning | str, category: type[Warning], filename: str, lineno: int, file: Any = None, line: Any = None
) -> None:
    """A :class:`PlausibilityWarning` or :class:`CacheWarning` as one line ``Warning: ...`` on
    stderr; others as Python shows them."""
    from edmsim.fmu import FmuWarning

    if issubclass(category, (PlausibilityWarning, CacheWarning, FmuWarning)):
        click.echo(f"Warning: {message}", err=True)
    else:
        click.echo(warnings.formatwarning(message, category, filename, lineno, line), err=True, nl=False)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="edmsim")
def main() -> None:
    """EDM servo gap control simulator after Lee et al. 2016."""


for _command in (
    tools.params, run.simulate, run.reproduce, studies.sweep, studies.tune, studies.fit, studies.compare,
    studies.benchmark, tools.app, tools.export_fmu, tools.cache, run.machine, run.pulse,
):
    main.add_command(_command)
