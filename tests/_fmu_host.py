"""A co-simulation host for the FMU tests, run in a fresh process: fmpy loads the FMU, whose
binary starts the Python inside it, as an importing tool would.

``python _fmu_host.py FMU FMI STOP_S STEP_S [NAME=VALUE ...] [--tune T_S NAME=VALUE]``
prints one JSON object: the time, electrode position and motor voltage at every
communication point (``simulate_fmu`` without ``--tune``; a loop of ``doStep`` with the
change at ``T_S`` with it), the FMI call that failed (``error``, if any) and the messages the
FMU logged.
"""

from __future__ import annotations

import json
import os
import sys
from typing import Any

OUTPUTS = ["electrode_position_m", "motor_voltage_v"]


def _pairs(items: list[str]) -> dict[str, float]:
    return {name: float(value) for name, _, value in (item.partition("=") for item in items)}


def main(argv: list[str]) -> dict[str, Any]:
    from fmpy import simulate_fmu  # imported here, so that collecting this file needs no fmpy

    fmu, fmi, stop_s, step_s, rest = argv[0], int(argv[1]), float(argv[2]), float(argv[3]), argv[4:]
    tune = rest[rest.index("--tune") + 1:] if "--tune" in rest else None
    start = _pairs(rest[: rest.index("--tune")] if tune else rest)
    messages: list[list[Any]] = []

    def logger(*args: Any) -> None:  # FMI 2 passes five arguments, FMI 3 four: status, category and message last
        message = args[-1].decode() if isinstance(args[-1], bytes) else str(args[-1])
        messages.append([int(args[-3]), message])

    out: dict[str, Any] = {"messages": messages, "error": None}
    try:
        if tune is None:
            result = simulate_fmu(fmu, stop_time=stop_s, step_size=step_s, output_interval=step_s, output=OUTPUTS,
                                  start_values=start, logger=logger, debug_logging=True)
            columns = [result["time"], *(result[name] for name in OUTPUTS)]
            out["rows"] = [list(map(float, row)) for row in zip(*columns, strict=True)]
        else:
            out["rows"] = _tuned(fmu, fmi, stop_s, step_s, start, float(tune[0]), _pairs(tune[1:]), logger)
    except Exception as err:  # what an importing tool sees: the failed call and its status
        out["error"] = str(err)
    return out


def _tuned(fmu: str, fmi: int, stop_s: float, step_s: float, start: dict[str, float], at_s: float,
           change: dict[str, float], logger: Any) -> list[list[float]]:
    """``doStep`` by ``doStep``, setting ``change`` at ``at_s``."""
    from fmpy import extract, instantiate_fmu, read_model_description

    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    instance = instantiate_fmu(extract(fmu), md, "CoSimulation", logger=logger, debug_logging=True)
    get, put = (instance.getReal, instance.setReal) if fmi == 2 else (instance.getFloat64, instance.setFloat64)
    if fmi == 2:
        instance.setupExperiment(startTime=0.0)
    instance.enterInitializationMode()
    for name, value in start.items():
        put([vr[name]], [value])
    instance.exitInitializationMode()
    refs = [vr[name] for name in OUTPUTS]
    rows = [[0.0, *get(refs)]]
    steps = round(stop_s / step_s)
    for k in range(steps):
        if abs(k * step_s - at_s) < 0.5 * step_s:
            for name, value in change.items():
                put([vr[name]], [value])
        instance.doStep(k * step_s, step_s)
        rows.append([(k + 1) * step_s, *get(refs)])
    instance.terminate()
    instance.freeInstance()
    return rows


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1:])), flush=True)
    # pythonfmu3's wrapper can corrupt a Python host's C heap: the process may then abort at
    # exit ("corrupted double-linked list", in libgfortran's exit handler), after the FMU's
    # work is done (docs/fmu.md, "Limits"). Ending here keeps that known defect, which these
    # tests do not judge, from failing them at random.
    os._exit(0)
