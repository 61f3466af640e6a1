"""Measured data shipped with edmsim, each file with its citation and licence in its header.

* ``sparc_craters.csv``: measured single-discharge craters of the SPARC wire-EDM simulator's
  current modes (E. Gonzalez Sanchez, github.com/geduardo/SPARC, MIT License): area, depth and
  half-ellipsoid volume per discharge, by discharge current; read by :func:`sparc_craters`.
"""

from __future__ import annotations

from importlib import resources

import pandas as pd

__all__ = ["sparc_craters"]


def sparc_craters() -> pd.DataFrame:
    """SPARC's measured craters, one row per current mode: ``mode``, ``current_a``, ``area_um2``,
    ``area_std_um2``, ``depth_um``, ``volume_um3`` and ``volume_std_um3`` (per discharge).

    >>> first = sparc_craters().iloc[0]
    >>> first["mode"], int(first["current_a"]), float(first["volume_um3"])
    ('I1', 30, 2163.6174)
    """
    with resources.files(__package__).joinpath("sparc_craters.csv").open(encoding="utf-8") as f:
        return pd.read_csv(f, comment="#")
