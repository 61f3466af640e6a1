"""The composed systems (``edmsim.engine.system``): the layout comes from the components'
declarations, each compiled function writes exactly its own slots, wiring mistakes are
refused, the generated kernel is cached on disk, and the generic integrator solves a hybrid
system that has nothing to do with EDM to its analytic answer."""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import _ball
import _prothero
import _touch
import numpy as np
import pytest

from edmsim import lee2016
from edmsim.components.base import Component, Input, State, slots
from edmsim.components.controllers import CONTROLLERS, pid
from edmsim.components.process import PROCESS_MODELS
from edmsim.engine.system import System, WiringError
from edmsim.simulation.experiments import EXPERIMENTS, system_for

SENTINEL = -123456.789


@pytest.mark.parametrize("experiment", list(EXPERIMENTS))
def test_layout_is_the_concatenation_of_the_declarations(experiment: str) -> None:
    system = system_for(experiment)
    assert system.state_names == tuple(s.name for c in system.components for s in c.states)
    assert system.signal_names == ("time_s", *(s.name for c in system.components for s in c.signals))
    assert len(system.pack(lee2016())) == system.n_params == len(system.param_names)
    ends = dict.fromkeys(("x", "mode", "mem", "p", "guards"), 0)
    ends["signals"] = 1
    for c in system.components:  # contiguous slices, in evaluation order, sized as declared
        s = system.slices[c.name]
        sizes = {"x": len(c.states), "mode": len(c.modes), "mem": len(c.memory), "p": len(c.params),
                 "guards": len(c.guards), "signals": len(c.signals)}
        for part, size in sizes.items():
            assert getattr(s, part) == (ends[part], ends[part] + size), (c.name, part)
            ends[part] += size


@pytest.mark.parametrize("experiment", list(EXPERIMENTS))
def test_every_component_packs_its_declared_params_by_name(experiment: str) -> None:
    """Each kind and model, with the servo motions: every pack gives exactly its component's
    declared names, in order (else :meth:`Component.packed` raises)."""
    preset = lee2016().with_values({"motions.jump_enabled": True})
    for kind in CONTROLLERS:
        params = preset if kind == preset.controller.kind else preset.with_values({"controller.kind": kind})
        for process in PROCESS_MODELS:
            for component in EXPERIMENTS[experiment].components(kind, process, motions=True):
                assert tuple(component.pack(params)) == component.params
                assert len(component.packed(params)) == len(component.params)


@pytest.mark.parametrize(("changed", "message"), [
    (lambda v: {"ki_v_per_m_s": v["ki_v_per_m_s"], "kp_v_per_m": v["kp_v_per_m"],
                **{k: x for k, x in v.items() if k not in ("kp_v_per_m", "ki_v_per_m_s")}},
     "component 'pid': its pack gives 'ki_v_per_m_s' in slot 0, where its params declare 'kp_v_per_m': give the "
     "values in the declared order."),
    (lambda v: {k: x for k, x in v.items() if k != "kd_v_s_per_m"},
     "component 'pid': its pack gives no value for its param 'kd_v_s_per_m'."),
    (lambda v: {**v, "kd_filter_s": 1e-3},
     "component 'pid': its pack gives 'kd_filter_s', which is not among its params"),
], ids=["two swapped", "one missing", "one extra"])
def test_a_pack_with_swapped_missing_or_extra_names_is_refused_naming_the_component_and_the_field(
    changed, message: str
) -> None:
    """Two values swapped by name, a missing or an extra name: the run is refused before it
    starts, in one sentence, where a check of the length alone let a swap run."""
    wrong = dataclasses.replace(pid.COMPONENT, pack=lambda params: changed(pid.pack(params)))
    with pytest.raises(ValueError, match="^" + re.escape(message)):
        wrong.packed(lee2016())
    with pytest.raises(ValueError, match=re.escape(message)):
        System([c if c is not pid.COMPONENT else wrong for c in system_for("servo").components]).pack(lee2016())


def _state_in_motion(experiment: str):
    """A mid-run state of the nonlinear system (every mode has been visited by then)."""
    system = system_for(experiment)
    params = lee2016()
    p = system.pack(params)
    run = system.run(p, 0.03, params.solver)
    x = run.x_end
    mode, mem = np.zeros(max(system.n_modes, 1), np.int64), np.zeros(max(system.n_memory, 1))
    assert system.module.start(x, mode, mem, p, np.zeros(max(system.n_guards, 1)))
    return system, x, mode, mem, p


@pytest.mark.parametrize("experiment", list(EXPERIMENTS))
def test_each_component_writes_all_of_its_slots_and_nothing_else(experiment: str) -> None:
    """A stale layout (a component writing a slot it did not declare, or leaving one out)
    shows as a sentinel overwritten outside its slice or left inside it."""
    system, x, mode, mem, p = _state_in_motion(experiment)
    wires = dict(zip(system.wires, system.module._wires(0.03, x, mode, mem, p), strict=True))
    for c in system.components:
        s = system.slices[c.name]
        args = (0.03, x[slice(*s.x)], mode[slice(*s.mode)], mem[slice(*s.mem)], p[slice(*s.p)])
        inputs = tuple(wires.get(i.name, i.default) for i in c.inputs)
        for fn, size in (("derivatives", len(c.states)), ("guards", len(c.guards)), ("record", len(c.signals))):
            if not size:
                continue
            padded = np.full(size + 4, SENTINEL)
            getattr(c.compiled, fn)(*args, *inputs, padded[2:-2])
            assert np.all(padded[:2] == SENTINEL) and np.all(padded[-2:] == SENTINEL), (c.name, fn)
            assert not np.any(padded[2:-2] == SENTINEL), (c.name, fn, padded[2:-2])
            assert np.all(np.isfinite(padded)), (c.name, fn)


@pytest.mark.parametrize("experiment", list(EXPERIMENTS))
def test_no_derivative_reads_a_quadrature(experiment: str) -> None:
    """A state declared a quadrature (an energy account, left out of the stiff solver's
    Jacobian) changes no derivative, guard or wire when it is changed, whatever its value."""
    system, x, mode, mem, p = _state_in_motion(experiment)
    quadratures = [j for j, s in enumerate(s for c in system.components for s in c.states) if s.quadrature]
    assert quadratures  # the servo drive's energy accounts
    mod = system.module
    dx, g = np.zeros(system.n_states), np.zeros(max(system.n_guards, 1))
    mod.rhs(0.03, x, mode, mem, p, dx)
    mod.guards(0.03, x, mode, mem, p, g)
    wires = mod._wires(0.03, x, mode, mem, p)
    for j in quadratures:
        shifted = x.copy()
        shifted[j] = 1e3 * (1.0 + abs(x[j]))
        dx2, g2 = np.zeros_like(dx), np.zeros_like(g)
        mod.rhs(0.03, shifted, mode, mem, p, dx2)
        mod.guards(0.03, shifted, mode, mem, p, g2)
        assert np.array_equal(dx, dx2) and np.array_equal(g, g2), system.state_names[j]
        assert mod._wires(0.03, shifted, mode, mem, p) == wires, system.state_names[j]


@pytest.mark.parametrize("experiment", list(EXPERIMENTS))
def test_the_system_functions_fill_every_slot(experiment: str) -> None:
    system, x, mode, mem, p = _state_in_motion(experiment)
    dx, g = np.full(system.n_states, np.nan), np.full(system.n_guards, np.nan)
    out = np.full((1, system.n_signals), np.nan)
    system.module.rhs(0.03, x, mode, mem, p, dx)
    system.module.guards(0.03, x, mode, mem, p, g)
    system.module.record(0.03, x, mode, mem, p, out, 0)
    assert np.all(np.isfinite(dx)) and np.all(np.isfinite(g)) and np.all(np.isfinite(out))


@pytest.mark.parametrize("experiment", list(EXPERIMENTS))
def test_a_signal_of_one_state_is_what_the_recording_writes_in_every_mode(experiment: str) -> None:
    """``state_signal`` gives each column of ``STATE_SIGNAL`` from the value of its one state,
    to the bit as ``record`` writes it from the whole state, in every combination of the
    modes (a signal that is its state in some modes only, as the gap is, fails here)."""
    system, x, mode, mem, p = _state_in_motion(experiment)
    mod = system.module
    columns = [k for k in range(system.n_signals) if mod.STATE_SIGNAL[k]]
    assert "electrode_position_m" in [system.signal_names[k] for k in columns]
    modes = [(system.mode_index(m.name), len(m.values)) for c in system.components for m in c.modes]
    row = np.empty((1, system.n_signals))
    for values in itertools.product(*(range(n) for _, n in modes)):
        for (slot, _), v in zip(modes, values, strict=True):
            mode[slot] = v
        mod.record(0.03, x, mode, mem, p, row, 0)
        for k in columns:
            j = mod.SIGNAL_STATE[k]
            value = mod.state_signal(k, 0.03 if j < 0 else x[j], p)
            assert np.float64(value).tobytes() == row[0, k].tobytes(), (system.signal_names[k], values)


SMOOTH_CASES = [
    ("open-loop", "pid", "average"), ("servo", "pid", "average"), ("edm", "pid", "average"), ("edm", "pid", "pulse"),
    ("servo", "compensated_pid", "average"), ("servo", "sliding_mode", "average"), ("servo", "fuzzy", "average"),
]


def _scaled_jacobian(system: System, t: float, x: np.ndarray, mode: np.ndarray, mem: np.ndarray, p: np.ndarray,
                     delta: float) -> np.ndarray:
    """Forward differences of the right-hand side in the held modes, increments ``delta``
    relative to each state or its scale (as the stiff solver's), scaled by the state scales."""
    mod, scales, n = system.module, system.state_scales, system.n_states
    f0, f1, jac = np.zeros(n), np.zeros(n), np.zeros((n, n))
    mod.rhs(t, x, mode, mem, p, f0)
    for j in range(n):
        shifted = x.copy()
        shifted[j] += delta * max(abs(x[j]), scales[j])
        mod.rhs(t, shifted, mode, mem, p, f1)
        jac[:, j] = (f1 - f0) / (shifted[j] - x[j])
    return jac * scales[None, :] / scales[:, None]


@pytest.mark.parametrize(("experiment", "controller", "process"), SMOOTH_CASES)
def test_inside_a_mode_the_right_hand_side_is_smooth(experiment: str, controller: str, process: str) -> None:
    """Every kink and jump is a mode change, so the right-hand side with the modes held is
    smooth and Rodas4's difference Jacobian is its slope. Along the first second of the
    nonlinear run, increments 100 times apart give Jacobians within 1 % of the largest
    (scaled) entry. An increment that straddles a kink shows as an O(1) difference: the gear
    contact's pushing-only clip gave up to 0.93 and the compensated PID's saturations 4.5
    before they became modes; smooth nonlinearity stays below 3e-4 (eq. 6's delta^6.57)."""
    params = lee2016().with_values({"controller.kind": controller, "process.model": process})
    system = system_for(experiment, controller, process)
    p = system.pack(params)
    worst = 0.0
    for t in np.arange(1, 101) * 0.01:
        x = system.run(p, t, params.solver.replace(output_interval_s=0.01)).x_end
        mode, mem = np.zeros(max(system.n_modes, 1), np.int64), np.zeros(max(system.n_memory, 1))
        assert system.module.start(x, mode, mem, p, np.zeros(max(system.n_guards, 1)))
        coarse = _scaled_jacobian(system, t, x, mode, mem, p, 1.5e-6)
        fine = _scaled_jacobian(system, t, x, mode, mem, p, 1.5e-8)
        worst = max(worst, float(np.max(np.abs(coarse - fine)) / np.max(np.abs(fine))))
    assert worst <= 1e-2


def test_slot_constants_follow_the_declaration_by_name() -> None:
    states = (State("a_m", "a"), State("b_m", "b"))
    assert slots(states, "b_m", "a_m") == (1, 0)
    with pytest.raises(ValueError, match="not declared"):
        slots(states, "c_m")


@pytest.mark.parametrize("what", ["signal", "state", "parameter", "mode", "guard"])
def test_an_unknown_name_is_refused_naming_what_it_is_and_the_choices(what: str) -> None:
    system = system_for("servo")
    index = {"signal": system.signal_index, "state": system.state_index, "parameter": system.param_index,
             "mode": system.mode_index, "guard": system.guard_index}[what]
    names = {"signal": system.signal_names, "state": system.state_names, "parameter": system.param_names,
             "mode": system.mode_names, "guard": tuple(g.name for g in system.guard_list)}[what]
    assert [index(name) for name in names] == list(range(len(names)))
    with pytest.raises(KeyError, match=re.escape(f"no {what} 'nothing_m'; available: {', '.join(names)}")):
        index("nothing_m")


def _part(name: str, inputs: tuple[str, ...] = (), outputs: tuple[str, ...] = (), feed: bool = True) -> Component:
    return Component(
        name=name, module="tests._none", inputs=tuple(Input(i) for i in inputs),
        feedthrough=inputs if feed else (), outputs=outputs,
    )


def test_a_wire_with_two_providers_is_refused() -> None:
    with pytest.raises(WiringError, match="'u' is an output of both 'a' and 'b'"):
        System([_part("a", outputs=("u",)), _part("b", outputs=("u",))])


def test_a_required_wire_that_nobody_provides_is_refused() -> None:
    with pytest.raises(WiringError, match="needs the wire 'e'"):
        System([_part("a", inputs=("e",), outputs=("u",))])


def test_an_algebraic_loop_is_refused_and_the_same_loop_through_a_state_is_not() -> None:
    with pytest.raises(WiringError, match="algebraic loop"):
        System([_part("a", inputs=("y",), outputs=("u",)), _part("b", inputs=("u",), outputs=("y",))])
    # the plant's output is its state: no direct feedthrough, no loop
    ok = System([_part("a", inputs=("y",), outputs=("u",)), _part("b", inputs=("u",), outputs=("y",), feed=False)])
    assert [c.name for c in ok.components] == ["b", "a"]


def test_one_generated_module_per_combination_named_by_its_sources() -> None:
    servo = system_for("servo")
    again = System(EXPERIMENTS["servo"].components())
    assert again.module is servo.module  # same combination, same kernel
    assert system_for("edm").module is not servo.module
    path = Path(servo.module.__file__)
    assert path.name.startswith("edmsim_system_") and path.read_text(encoding="utf-8") == servo.source()


def test_a_fresh_process_loads_the_compiled_kernel_from_the_disk_cache() -> None:
    system_for("servo").module.integrate  # noqa: B018 - compiled (and cached) by the earlier tests
    code = textwrap.dedent(
        """
        import edmsim
        from edmsim.simulation.experiments import system_for
        edmsim.simulate(edmsim.lee2016(), "servo")
        stats = system_for("servo").module.integrate.stats
        print(sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))
        """
    )
    hits, misses = map(int, subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                           check=True).stdout.split())
    assert (hits, misses) == (1, 0)


# --- the generic integrator on a system it was not written for ---------------------------------------
def _ball_run(duration_s: float, rtol: float):
    system = System([_ball.COMPONENT])
    solver = lee2016().solver.replace(rtol=rtol, atol=rtol * 1e-3, output_interval_s=1e-3, max_step_s=1e-2)
    run = system.run(system.pack(lee2016()), duration_s, solver)
    assert run.status == 0, run.message
    return run


def _ball_analytic(t: float, h0: float = 1.0, e: float = 0.8, g: float = _ball.GRAVITY_M_S2):
    """Height and impacts of the bouncing ball at time t (free fall between impacts)."""
    t_hit, v, impacts = math.sqrt(2 * h0 / g), math.sqrt(2 * g * h0), 0
    if t < t_hit:
        return h0 - 0.5 * g * t * t, 0
    while True:
        impacts += 1
        v *= e  # speed just after the impact
        flight = 2 * v / g
        if t < t_hit + flight:
            s = t - t_hit
            return v * s - 0.5 * g * s * s, impacts
        t_hit += flight


@pytest.mark.parametrize("rtol", [1e-6, 1e-9])
def test_bouncing_ball_meets_the_floor_at_the_analytic_impact_times(rtol: float) -> None:
    run = _ball_run(3.0, rtol)
    t = run.column("time_s")
    height = run.column("height_m")
    expected = np.array([_ball_analytic(tk)[0] for tk in t])
    assert np.max(np.abs(height - expected)) <= 100 * rtol
    assert run.stats["events"] == _ball_analytic(3.0)[1]
    assert height.min() >= -1e-12  # never through the floor


def test_time_events_fire_exactly_once_per_period() -> None:
    """Events at t = 0, 0.01, 0.02, ...; an output row at an event instant holds the value
    just before the event (its left limit), so a row at t shows the events strictly before t."""
    run = _ball_run(1.0, 1e-8)
    samples = run.column("samples")
    t = run.column("time_s")
    assert samples[-1] == 100  # 0, 0.01, ..., 0.99; the event at 1.0 is the run's last act
    assert np.all(samples == np.ceil(t / 0.01 - 1e-9))


# --- guards inside long steps, and stiff phases --------------------------------------------------------
def _touch_system(stop_m: float = _touch.STOP_M):
    system = System([_touch.TOUCH])
    p = system.pack(lee2016())
    p[system.param_index("touch.stop_m")] = stop_m
    return system, p


def _free_step_ends(duration_s: float, solver) -> tuple[np.ndarray, np.ndarray]:
    """Times and positions at the ends of the steps the solver takes on the free oscillator
    (the stop out of reach), one step per call of ``advance``."""
    system, p = _touch_system(stop_m=2.0 * _touch.AMPLITUDE_M)
    mod = system.module
    work, stats = np.zeros((mod.N_WORK, system.n_states)), np.zeros(mod.N_STATS, np.int64)
    mode, mem = np.zeros(system.n_modes, np.int64), np.zeros(system.n_memory)
    g = np.zeros((mod.N_GUARD_ROWS, system.n_guards))
    work[0] = system.initial_state(p)
    assert mod.start(work[0], mode, mem, p, g[1])
    mod.fresh_solver(work, 1e-7)
    rows = int(solver.max_step_s / duration_s) + 2
    out, every, sig = np.zeros((system.n_signals, rows)), np.arange(system.n_signals), np.zeros((1, system.n_signals))
    times, positions, t, fresh = [0.0], [work[0, 0]], 0.0, True
    while t < duration_s:
        status, _, t = mod.advance(p, t, duration_s, duration_s, 1, solver.rtol, system.atol(solver),
                                   solver.max_step_s, solver.max_steps, 0, out, 0, rows, every, sig, stats, work, mode,
                                   mem, g, 0, fresh)
        assert status == 0
        times.append(t)
        positions.append(work[0, 0])
        fresh = False
    return np.array(times), np.array(positions)


def test_a_contact_inside_one_step_is_caught_and_located_at_its_analytic_instants() -> None:
    """The 45 ms contact lies inside one step of the free path, whose two ends are both
    clear of the stop: a check of the guards at the ends of steps (the integrator before
    the dense-output check) finds nothing. The dense-output check finds the touch and the
    release at their analytic instants, to within what the path's own error allows: a
    position error dz moves the instant by dz / |dz/dt|, and the probe meets the stop slowly
    (A w cos(asin(c/A)) = 0.045 m/s)."""
    solver = lee2016().solver.replace(rtol=1e-6, atol=1e-9, max_step_s=1.0, output_interval_s=1e-3)
    a, w, c = _touch.AMPLITUDE_M, _touch.ANGULAR_FREQUENCY_RAD_S, _touch.STOP_M
    touch_s, release_s = math.asin(c / a) / w, (math.pi - math.asin(c / a)) / w
    times, positions = _free_step_ends(3.0, solver)
    inside = np.flatnonzero((times[:-1] < touch_s) & (times[1:] > release_s))
    assert inside.size == 1, "precondition: the whole contact lies inside one step"
    assert np.all(positions < c), "the ends of every step are clear of the stop: an end check sees nothing"
    system, p = _touch_system()
    run = system.run(p, 3.0, solver)
    assert run.status == 0 and run.stats["events"] == 2
    path_error_m = np.max(np.abs(run.column("position_m") - a * np.sin(w * run.column("time_s"))))
    assert path_error_m <= 10 * solver.rtol * a
    allowed_s = 2.0 * path_error_m / (a * w * math.cos(w * touch_s))
    assert abs(run.column("touched_s")[-1] - touch_s) <= allowed_s
    assert abs(run.column("left_s")[-1] - release_s) <= allowed_s
    assert run.column("touching")[-1] == 0.0


@pytest.mark.parametrize("method", ["dopri5", "auto"])
@pytest.mark.parametrize("rtol", [1e-4, 1e-6, 1e-8])
def test_prothero_robinson_stiff_equation_is_solved_within_a_few_rtol(method: str, rtol: float) -> None:
    """y' = lam (y - sin t) + cos t with lam = -1e5 over 3 s: the error at every output row
    (dense output inside long steps included) stays below 5 rtol with either method. The
    explicit method is held at its stability limit (|h lam| <= 3.3, so >= 3 s |lam| / 3.3
    steps whatever rtol); Rodas4, switched in by the stiffness detection, takes a fifth of
    them or fewer (at rtol 1e-8 it runs at 1e-10, and its dense output's defect control at
    that tolerance sets the steps)."""
    system = System([_prothero.COMPONENT])
    solver = lee2016().solver.replace(rtol=rtol, atol=rtol, max_step_s=0.1, output_interval_s=1e-3, method=method,
                                      max_steps=10**6)
    run = system.run(system.pack(lee2016()), 3.0, solver)
    assert run.status == 0, run.message
    t = run.column("time_s")
    assert np.max(np.abs(run.column("y") - np.sin(t))) <= 5 * rtol
    limit = 3.0 * abs(_prothero.LAMBDA_PER_S) / 3.3
    if method == "dopri5":
        assert run.stats["steps"] >= 0.9 * limit and run.stats["stiff_steps"] == 0
    else:
        assert run.stats["steps"] <= 0.2 * limit and run.stats["stiff_steps"] > 0.5 * run.stats["steps"]
