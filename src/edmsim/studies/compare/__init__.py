"""The comparison the paper asks for: ``edmsim compare``.

Lee et al. conclude that a PID tuned on the linear model is not good enough for the
nonlinear servo, and that control "needs to be improved". This tunes five controllers
with :func:`~edmsim.studies.tune.tune`, with one objective and budget, and judges them on
the servo and the EDM loop of the **nonlinear** plant only:

* ``linear-tuned PID``: the PID's gains tuned on the *linear* model (the paper's situation);
* ``PID re-tuned``: the same gains tuned on the nonlinear plant;
* ``compensated PID``: friction feed-forward and dead-zone inverse; its gains and the
  command band of the friction direction tuned;
* ``fuzzy``: the fuzzy PD's scales tuned;
* ``sliding mode``: surface slope, switching gain and boundary layer tuned.

How the winner is found, and how sure the comparison is:

1. **Seeds.** Each contender is tuned from ``seeds`` independent seeds (``seed``,
   ``seed + 1``, ...) on the usual run of its experiment (0.5 s in ``lee2016``), and each
   tuning is validated on the long horizon (below): its tuned set is the best of its
   feasible candidates (:data:`VALIDATION_CANDIDATES`) that still meets the constraints
   there, or its start (not feasible) if none does.
2. **Runs judged.** Every tuned set runs on the nonlinear plant over the long horizon: the
   nominal plant and ``plants`` perturbed ones (:data:`~edmsim.studies.plants.PLANT_SCATTER`, drawn from ``seed``,
   the same for every contender), through the batch kernel, parallel over the cores.
3. **Feasible run**: :func:`~edmsim.studies.tune.violations` finds nothing: the run
   succeeds, never touches the workpiece, ends without a limit cycle and swings over its
   last quarter by at most 1 µm.
4. **Cost of a run**: ITAE + 0.5 × settling time, each relative to the reference run (the
   base parameter set on the *linear* model over the same horizon, so that the same
   yardstick serves every contender); an infeasible run costs
   :data:`~edmsim.studies.tune.PENALTY` × 1.5, above any feasible cost.
5. **Admissible**: every seed's tuned set is feasible on the nominal nonlinear plant. Only
   an admissible contender can win; if none is, the verdict says so and names no winner.
6. **Robust score**: the mean over the perturbed plants of the contender's cost on each
   plant (its mean over the seeds). An infeasible run weighs a penalty, so the score first
   counts infeasible runs, then the cost. The winner: the admissible contender with the
   lowest robust score.
7. **Significance**: each other contender against the winner, by the Wilcoxon
   signed-rank test of the per-plant costs, paired by plant, two-sided, with Holm's
   correction over the comparisons (:data:`ALPHA` = 5 %).

Why that test. The plants are shared, so the costs are paired, and pairing takes out what
a plant does to every controller alike (more friction costs them all). The costs are far
from normal: infeasible runs put a penalty mass at the top, and ratios of ITAE have a long
right tail, which rules out a paired *t*-test; the signed-rank test uses only the signs
and the ranks of the differences, so the penalty's size does not matter beyond being the
largest, and it is exact for up to 50 plants without ties. It keeps the sizes' order,
which the sign test throws away (more power on the same plants). Each plant's cost is
averaged over the seeds first: the plants are independent draws, so the pairs are
independent, and the tuning's scatter enters every pair. Holm's step-down bounds the
family-wise error of the comparisons without assuming them independent and rejects at
least what Bonferroni does. The winner is picked from the same data, so a significant
result reads "this one is worse than the winner on these plants"; "no significant
difference" means that the ranking of the two is not established.

The horizons (:data:`HORIZON_S`): 5 s for the EDM loop, where the eroding workpiece opens
the gap of a stuck electrode by about 1.7 µm/s until the controller breaks the stiction,
a stick-slip sawtooth with a period of about a second; 5 s hold several periods and the
last quarter at least one (the preset PID still drifts at 5 s and cycles with a 1.16 s
period at 10 s). 2 s for the position servo, whose motion ends by then: the preset PID's
error stays at +0.394 µm from 2 s to 60 s, the compensated PID's moves by 0.02 µm.

Besides the step metrics, two costs of each law: the voltage effort (RMS command over the
run) and the chattering (total variation of the command over the last half of the run, per
second: a relay that flips at 1 kHz between +-24 V scores 48 kV/s).

The package, by job:

* :mod:`~edmsim.studies.compare.study`: the contenders, their tuning from each seed, their
  runs on the nominal and the perturbed plants, the ranking and the paired tests;
* :mod:`~edmsim.studies.compare.report`: ``compare.md``, ``compare.json``, the figures and
  the tuned sets (:func:`run_compare`);
* shared with the machining benchmark: the perturbed plants (:mod:`edmsim.studies.plants`)
  and the signed-rank test with Holm's correction (:mod:`edmsim.studies.statistics`).
"""

from edmsim.studies.compare.report import run_compare
from edmsim.studies.compare.study import (
    ALPHA,
    CONTENDERS,
    HORIZON_S,
    MAX_TAIL_SWING_M,
    OBJECTIVE,
    OUTPUT_INTERVAL_S,
    VALIDATION_CANDIDATES,
    Contender,
    Entry,
    PairedTest,
    Ranking,
    Tuned,
    compare_controllers,
    control_costs,
    evaluate,
    paired_tests,
    rank,
    reference_metrics,
    tune_contender,
)

__all__ = [
    "ALPHA",
    "CONTENDERS",
    "HORIZON_S",
    "MAX_TAIL_SWING_M",
    "OBJECTIVE",
    "OUTPUT_INTERVAL_S",
    "VALIDATION_CANDIDATES",
    "Contender",
    "Entry",
    "PairedTest",
    "Ranking",
    "Tuned",
    "compare_controllers",
    "control_costs",
    "evaluate",
    "paired_tests",
    "rank",
    "reference_metrics",
    "run_compare",
    "tune_contender",
]
