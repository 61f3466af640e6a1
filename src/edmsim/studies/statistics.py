"""The paired test ``edmsim compare`` and the machining benchmark share: the two-sided
Wilcoxon signed-rank test of paired differences, Holm-corrected over a family of them
(:func:`signed_rank_holm`). Why this test, for costs with a penalty mass and a long tail:
the docstring of :mod:`edmsim.studies.compare`."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["signed_rank_holm"]


def signed_rank_holm(differences: Sequence[np.ndarray], *, alpha: float) -> list[tuple[float, float, bool]]:
    """For each array of paired differences: the two-sided Wilcoxon signed-rank p-value
    (zero differences dropped; all zero: p = 1), its Holm-corrected value over all the arrays
    (``statsmodels``' ``multipletests``) and whether it is significant at ``alpha``."""
    from scipy.stats import wilcoxon
    from statsmodels.stats.multitest import multipletests  # type: ignore[import-untyped]

    if not differences:
        return []
    raw = [1.0 if not np.any(d) else float(wilcoxon(d).pvalue) for d in differences]
    reject, holm, _, _ = multipletests(raw, alpha=alpha, method="holm")
    return [(p, float(q), bool(r)) for p, q, r in zip(raw, holm, reject, strict=True)]
