"""python-control interop: the linear servo and the EDM loop linearised about the reference
gap as state-space and transfer-function models, the nonlinear plant as an ``nlsys``,
describing functions of the servo's nonlinearities, and limit cycles predicted from them.

Linear model (the ``linear`` model of :meth:`SystemParams.linear`): eqs. (1)-(2) with the
whole drivetrain reflected to the motor, ``J_eq = J_m + (J_s + m r^2) / n^2`` and
``B_eq = B_m + B_s / n^2``, electrode ``z = z0 - (r / n) theta_m``; the PID of eq. (4) with
its derivative filter, ``C(s) = Kp + Ki / s + Kd s / (T_f s + 1)``, on ``e = z - z_ref``.

EDM loop about the reference gap ``delta_ref`` (eq. 6 at ``t_d,ref``): the gap deviation
``d = delta - delta_ref`` obeys ``d' = -g omega + r(delta)`` with the workpiece's recession
speed ``r`` of eq. (5); the sensor sees ``V_g = V_ref + S d`` with the slope of eq. (7)
through eq. (6),

.. math:: S = \\frac{dV_g}{d\\delta} = \\frac{V_{max}(t_{on} + t_{off}) - V_{arc} t_{on}}{(t_{on} + t_{off} + t_d)^2}
   \\cdot \\frac{k\\, t_d}{\\delta}\\Big|_{\\delta_{ref}}

(``k`` = 6.57, the exponent of eq. 6), through its averaging filter; the error is
``e = Kc (V_m - V_ref)``, which is ``d`` itself when ``Kc = 1/S`` (the preset's choice), so
the EDM loop is the position loop with the sensor filter in its feedback path.

Both are derived by hand, for the PID; :func:`linearize_composition` takes the Jacobians of
any composition (any controller kind, plant law and process model) from its compiled
right-hand side, and the hand-derived models are its test oracle.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, overload

import numpy as np

from edmsim.components.controllers.pid import PIDParams
from edmsim.components.nonlinearities import backlash_play, dead_zone
from edmsim.config.blocks import BacklashParams, FrictionParams, SystemParams, checked_params
from edmsim.errors import ParameterError, SimulationError
from edmsim.simulation.experiments import experiment_spec, system_of
from edmsim.simulation.operating_point import OperatingPoint

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.engine.system import System

__all__ = [
    "BacklashNonlinearity",
    "DeadZoneNonlinearity",
    "FrictionNonlinearity",
    "LimitCycle",
    "LimitCycleReport",
    "LinearComposition",
    "LinearEDM",
    "LinearServo",
    "OperatingPoint",
    "linearize",
    "linearize_composition",
    "predict_limit_cycles",
    "to_nlsys",
]


def _import_control() -> Any:
    try:
        import control
    except ImportError:  # pragma: no cover - control is in the test and bench extras
        raise ParameterError("python-control is not installed: pip install control (or the [test] extra).") from None
    return control


@dataclass(frozen=True)
class LinearServo:
    """The linear servo in python-control form. ``plant``: drive voltage (V) to electrode
    displacement ``z - z0`` (m), states current, motor speed, motor angle. ``controller``:
    error (m) to voltage. ``closed_loop``: reference displacement ``z_ref - z0`` (m) to
    ``z - z0``, states current, speed, angle, integral, derivative filter. ``*_tf``: the same
    as transfer functions (from rest: the closed-loop transfer function includes the
    derivative's response to a reference step, which edmsim's start avoids; see
    :meth:`servo_response`)."""

    plant: Any
    controller: Any
    closed_loop: Any
    params: SystemParams

    @property
    def plant_tf(self) -> Any:
        """``plant`` as a transfer function."""
        return _import_control().ss2tf(self.plant)

    @property
    def controller_tf(self) -> Any:
        """``controller`` as a transfer function."""
        return _import_control().ss2tf(self.controller)

    @property
    def closed_loop_tf(self) -> Any:
        """``closed_loop`` as a transfer function (from rest, see the class docstring)."""
        return _import_control().ss2tf(self.closed_loop)

    def servo_response(self, time_s: np.ndarray) -> np.ndarray:
        """The electrode position of edmsim's ``servo`` experiment on the linear model: the
        closed loop under the constant reference, from edmsim's start (at rest, the
        derivative filter on the initial error, so no derivative kick)."""
        ct = _import_control()
        e = self.params.experiment
        r = e.servo_target_position_m - e.initial_electrode_position_m
        x0 = np.array([0.0, 0.0, 0.0, 0.0, -r])  # e(0) = (z - z0) - r = -r
        response = ct.forced_response(self.closed_loop, time_s, np.full(len(time_s), r), X0=x0)
        return e.initial_electrode_position_m + np.asarray(response.outputs).ravel()


def _pid_block(params: SystemParams) -> PIDParams:
    """The PID block of ``params``, or a one-sentence refusal of another controller kind."""
    controller = checked_params(params).controller
    if not isinstance(controller, PIDParams):
        raise ParameterError(f"controller.kind = {controller.kind!r} is not allowed: linearize needs 'pid'.")
    return controller


def _servo_plant(p: SystemParams) -> tuple[np.ndarray, np.ndarray, float]:
    """Eqs. (1)-(2) with the drivetrain reflected to the motor: ``A``, ``B`` in the states
    (current, motor speed, motor angle) and ``g``, the electrode metres per motor radian."""
    m, d = p.motor, p.drivetrain
    ra, la = m.armature_resistance_ohm, m.armature_inductance_h
    kt, ke = m.torque_constant_nm_per_a, m.back_emf_constant_v_s_per_rad
    r = d.lead_m / (2 * math.pi)
    j = m.rotor_inertia_kg_m2 + (d.screw_inertia_kg_m2 + d.ram_mass_kg * r * r) / d.gear_ratio**2
    b = m.viscous_friction_nm_s_per_rad + d.screw_viscous_friction_nm_s_per_rad / d.gear_ratio**2
    a_p = np.array([[-ra / la, -ke / la, 0.0], [kt / j, -b / j, 0.0], [0.0, 1.0, 0.0]])
    return a_p, np.array([[1.0 / la], [0.0], [0.0]]), r / d.gear_ratio


def _pid(c: PIDParams) -> Any:
    """Eq. (4) with its derivative filter, error (m) to voltage; states integral I (V) and
    filter x_f (m): ``u = Kp e + I + Kd (e - x_f) / T_f``."""
    kp, ki, kd, tf = c.kp_v_per_m, c.ki_v_per_m_s, c.kd_v_s_per_m, c.derivative_filter_time_s
    return _import_control().ss([[0.0, 0.0], [0.0, -1.0 / tf]], [[ki], [1.0 / tf]], [[1.0, -kd / tf]], kp + kd / tf,
                                inputs="e", outputs="u", states=["integral", "filter"], name="pid")


@overload
def linearize(params: SystemParams, experiment: Literal["servo"] = "servo") -> LinearServo: ...
@overload
def linearize(params: SystemParams, experiment: Literal["edm"]) -> LinearEDM: ...
def linearize(params: SystemParams, experiment: str = "servo") -> LinearServo | LinearEDM:
    """The linear loop of ``params`` (its servo nonlinearities switched off) in python-control
    form, with the ``pid`` controller: the ``servo`` position loop (:class:`LinearServo`), or
    the ``edm`` loop linearised about the reference gap (:class:`LinearEDM`)."""
    checked_params(params)
    if experiment == "edm":
        return _linearize_edm(params)
    if experiment != "servo":
        raise ParameterError(f"experiment = {experiment!r} is not allowed: linearize supports 'servo' and 'edm'.")
    c = _pid_block(params)
    ct = _import_control()
    p = params.linear()
    la = p.motor.armature_inductance_h
    a_p, b_p, g = _servo_plant(p)
    plant = ct.ss(a_p, b_p, [[0.0, 0.0, -g]], 0.0, inputs="u", outputs="z", states=["current", "speed", "angle"],
                  name="plant")
    controller = _pid(c)
    ki, kd, tf = c.ki_v_per_m_s, c.kd_v_s_per_m, c.derivative_filter_time_s
    direct = c.kp_v_per_m + kd / tf
    # closed loop in the states (i, w, theta, I, x_f), input r = z_ref - z0: e = -g theta - r
    de = np.array([0.0, 0.0, -g, 0.0, 0.0])
    u_x = direct * de + np.array([0.0, 0.0, 0.0, 1.0, -kd / tf])
    a = np.zeros((5, 5))
    a[:3, :3] = a_p
    a[0] += u_x / la
    a[3] = ki * de
    a[4] = de / tf
    a[4, 4] -= 1.0 / tf
    bb = np.array([[-direct / la], [0.0], [0.0], [-ki], [-1.0 / tf]])
    closed = ct.ss(a, bb, np.array([[0.0, 0.0, -g, 0.0, 0.0]]), 0.0, inputs="r", outputs="z",
                   states=["current", "speed", "angle", "integral", "filter"], name="servo")
    return LinearServo(plant, controller, closed, params)


@dataclass(frozen=True)
class LinearEDM:
    """The EDM loop linearised about the reference gap, in python-control form; every signal
    is a deviation from the operating point (:class:`OperatingPoint`).

    ``plant``: inputs drive voltage ``u`` (V) and the workpiece's recession speed (m/s); states
    current, motor speed and gap deviation ``d = delta - delta_ref``; output ``gap`` (``d``, m).
    The recession speed of eq. (5) feeds back as ``r_0 + (dr/d delta) d``, so the plant
    carries the process slope. ``sensor``: inputs ``gap`` and a voltage disturbance (V) on
    ``V_g``; the averaging filter ``T_v dv/dt = S d + n - v`` (static when ``T_v = 0``);
    output the error ``e = Kc v`` (m). ``controller``: the PID, as in :class:`LinearServo`.
    ``closed_loop``: inputs ``recession_speed`` and ``voltage_disturbance``, output ``gap``.
    """

    plant: Any
    sensor: Any
    controller: Any
    closed_loop: Any
    operating_point: OperatingPoint
    params: SystemParams

    def edm_response(self, time_s: np.ndarray) -> np.ndarray:
        """The gap (m) of edmsim's ``edm`` experiment on the linear model, linearised: from
        its start (the electrode at rest at ``initial_electrode_position_m`` over the fresh
        workpiece, the filter settled, the PID at rest without derivative kick), under the
        workpiece's steady recession. Valid while the gap stays near the reference gap,
        where eqs. (6)-(7) are close to their tangent."""
        ct = _import_control()
        op = self.operating_point
        d0 = self.params.experiment.initial_electrode_position_m - op.reference_gap_m
        v0 = op.gap_voltage_slope_v_per_m * d0
        e0 = self.params.process.control_gain_m_per_v * v0
        x0 = [0.0, 0.0, d0, *([v0] if self.sensor.nstates else []), 0.0, e0]
        inputs = np.vstack([np.full(len(time_s), op.recession_speed_m_s), np.zeros(len(time_s))])
        response = ct.forced_response(self.closed_loop, time_s, inputs, X0=x0)
        return op.reference_gap_m + np.asarray(response.outputs).ravel()


def _linearize_edm(params: SystemParams) -> LinearEDM:
    """:func:`linearize` of the ``edm`` loop (see :class:`LinearEDM`)."""
    c = _pid_block(params)
    ct = _import_control()
    p = params.linear()
    op = OperatingPoint.of(p)
    a_p, b_p, g = _servo_plant(p)
    a = a_p.copy()
    a[2] = [0.0, -g, op.recession_slope_per_s]  # d' = -g w + r0 + (dr/d delta) d
    plant = ct.ss(a, np.hstack([b_p, [[0.0], [0.0], [1.0]]]), [[0.0, 0.0, 1.0]], 0.0, inputs=["u", "recession"],
                  outputs="gap", states=["current", "speed", "gap"], name="plant")
    kc, s, tv = p.process.control_gain_m_per_v, op.gap_voltage_slope_v_per_m, p.process.voltage_filter_time_s
    if tv > 0.0:
        sensor = ct.ss([[-1.0 / tv]], [[s / tv, 1.0 / tv]], [[kc]], 0.0, inputs=["gap", "disturbance"], outputs="e",
                       states=["measured_voltage"], name="sensor")
    else:
        sensor = ct.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), [[kc * s, kc]],
                       inputs=["gap", "disturbance"], outputs="e", name="sensor")
    controller = _pid(c)
    closed = ct.interconnect([plant, sensor, controller], inplist=["plant.recession", "sensor.disturbance"],
                             inputs=["recession_speed", "voltage_disturbance"], outlist=["plant.gap"], outputs="gap",
                             name="edm")
    return LinearEDM(plant, sensor, controller, closed, op, params)


# --- generic linearisation of a composition ------------------------------------------------------------
_FD_STEP = float(np.finfo(float).eps) ** (1.0 / 3.0)
"""The centre of the step ladder, relative: ``eps^(1/3)`` (about 6e-6), at which a plain
central difference balances its truncation error ``h^2 f'''/6`` against its rounding error
``eps f / h``."""
_FD_LADDER = tuple(range(-8, 13))
"""Steps ``2^k`` times the scaled one, smallest first: where a state's scale and its effect
differ (a position added to a larger one), the best step is found on the ladder, not guessed."""

_NO_JACOBIAN: dict[tuple[str, str], str] = {
    ("friction", "stuck"): "the motor shaft is held by static friction, so its speed is pinned at 0, where the "
                           "sliding friction switches sign",
    ("guideway", "stuck"): "the screw is held by the guideway's static friction, so its speed is pinned at 0, where "
                           "the sliding friction switches sign",
    ("stop", "on the workpiece"): "the electrode rests on the workpiece, so its speed is pinned at 0 by the contact",
    ("backlash", "gap"): "the gear teeth are apart, so the motor does not drive the screw (a model of motion that "
                         "stays inside the free play, with the loop open)",
}
"""Mode values in which a linear model is refused: a state pinned by a constraint (its
domain is a surface, not an open set) or, for the backlash gap, the transmission cut."""


@dataclass(frozen=True)
class LinearComposition:
    """A composition linearised at an operating point, in one held mode vector.

    ``model``: the python-control state-space model ``dx = A dx + B du``, ``dy = C dx + D du``
    of the deviations from the operating point, with named states (every state of the
    composition but its quadratures, the energy accounts that no derivative reads), inputs
    (a parameter's ``component.name`` as ``component_name``: python-control keeps the dot
    for ``subsystem.signal``) and outputs. ``state``, ``inputs``, ``outputs``: the operating
    point's values. ``drift``: ``f(x0, u0)``, the state derivatives there (zero at an equilibrium; off one,
    e.g. the EDM loop's steady feed, the linear model is that of the deviations from the
    trajectory through ``x0``, exact while ``A`` is constant along it). ``modes``: the held
    mode of every mode variable."""

    model: Any
    state: dict[str, float]
    inputs: dict[str, float]
    outputs: dict[str, float]
    drift: dict[str, float]
    modes: dict[str, str]


def _mode_vector(system: System, mode: np.ndarray, modes: Mapping[str, str]) -> None:
    """Set the mode variables named in ``modes`` (name -> value name), or refuse in one sentence."""
    declared = {m.name: m for c in system.components for m in c.modes}
    for name, value in modes.items():
        if name not in declared:
            raise ParameterError(f"modes = {name!r} is not a mode of this composition: choose from "
                                 f"{', '.join(declared)}.")
        if value not in declared[name].values:
            raise ParameterError(f"modes[{name!r}] = {value!r} is not allowed: choose from "
                                 f"{', '.join(map(repr, declared[name].values))}.")
        mode[system.mode_index(name)] = declared[name].values.index(value)


def linearize_composition(
    params: SystemParams,
    experiment: str = "servo",
    *,
    inputs: Sequence[str],
    outputs: Sequence[str],
    state: Mapping[str, float] | None = None,
    modes: Mapping[str, str] | None = None,
    time_s: float = 0.0,
) -> LinearComposition:
    """The Jacobians of the composed system of ``params`` in ``experiment`` (any controller
    kind, plant law and process model) at an operating point, as python-control models.

    The Jacobians are central differences of the same compiled ``rhs`` and ``record`` that the
    simulation integrates. The step is scaled per variable, ``eps^(1/3) max(|v|, scale)``
    (``scale``: a state's declared tolerance scale; a parameter's ``|v|``, or 1 if it is 0),
    and the derivative is taken on a ladder of steps ``2^-8 .. 2^12`` times that one:
    central differences, Richardson-extrapolated in pairs (error O(h^4)), for each entry the
    estimate nearest both its neighbours on the ladder. One step cannot serve a position
    that is added to a larger one (the workpiece's in the gap ``z + ell - w``): its rounding
    error would break the loop's translation invariance and leave a spurious slow pole. (The complex step would be exact
    to rounding, but the compiled kernel is specialised to float64 arrays and numba's
    ``math`` functions take no complex argument.)

    Parameters
    ----------
    params, experiment
        The composition, as :func:`~edmsim.simulation.experiments.simulate` builds it
        (``params.linear()`` for the linear servo).
    inputs
        Each either a parameter slot ``"component.name"`` of the composition (the reference
        ``position_reference.servo_target_position_m``, ``gap_sensor.reference_voltage_v``,
        a gain ...), or a state name: an additive rate on that state's derivative (a
        disturbance, e.g. ``workpiece_position_m``: the surface's speed).
    outputs
        Recorded signals (``electrode_position_m``, ``gap_m``, ``voltage_cmd_v`` ...).
    state
        State values (by name) of the operating point; the rest as the experiment's start
        sets them from these (0, or a filter settled on its input).
    modes
        Mode values (by name, e.g. ``{"friction": "sliding +"}``) held during the
        linearisation; the rest as the experiment's start settles them at ``state``.
    time_s
        The time of the operating point (for time-varying sources).

    Raises
    ------
    ParameterError
        For an unknown name; time events (a sampled controller, the pulse process, servo
        motions); a mode in which the Jacobian does not exist or the loop is cut
        (:data:`_NO_JACOBIAN`: a stuck shaft, the electrode on the workpiece, the backlash
        gap); an operating point
        on or outside a guard of its modes, within the difference stencil (a switch of the
        right-hand side, where only one-sided derivatives exist).
    """
    ct = _import_control()
    experiment_spec(experiment)
    system = system_of(checked_params(params), experiment)
    mod = system.module
    p = system.pack(params)
    given = dict(state or {})
    for name in given:
        if name not in system.state_names:
            raise ParameterError(f"state = {name!r} is not a state of this composition: choose from "
                                 f"{', '.join(system.state_names)}.")
    slots_given = np.array([system.state_index(name) for name in given], dtype=np.int64)
    values = np.array([float(v) for v in given.values()])
    x = np.zeros(system.n_states)
    x[slots_given] = values
    mode = np.zeros(max(system.n_modes, 1), np.int64)
    mem = np.zeros(max(system.n_memory, 1))
    mod.initial_state(x, mode, mem, p)  # the components' start from the given states (a filter on its input)
    x[slots_given] = values
    g = np.zeros(max(system.n_guards, 1))
    if not mod.start(x, mode, mem, p, g):
        raise ParameterError(f"state = {given!r} is not allowed: the modes do not settle at it (too many switches).")
    if mod.next_event_s(mem) < math.inf:
        timed = ", ".join(c.name for c in system.components if c.time_event)
        raise ParameterError(f"the composition's time events ({timed}) are not allowed: what they hold between events "
                             "is discrete state, with no continuous-time Jacobian; use a continuous controller "
                             "(sample_period_s = 0), the average process and no servo motions.")
    _mode_vector(system, mode, modes or {})
    held = {m.name: m.values[mode[k]] for k, m in enumerate(m for c in system.components for m in c.modes)}
    for name, value in held.items():
        if (name, value) in _NO_JACOBIAN:
            raise ParameterError(f"modes[{name!r}] = {value!r} is not allowed for linearisation: "
                                 f"{_NO_JACOBIAN[name, value]}.")

    quadrature = [s.quadrature for c in system.components for s in c.states]
    kept = np.array([k for k, q in enumerate(quadrature) if not q], dtype=np.int64)
    param_inputs, rate_inputs = [], []
    for k, name in enumerate(inputs):
        if name in system.param_names:
            param_inputs.append((k, system.param_index(name)))
        elif name in system.state_names and not quadrature[system.state_index(name)]:
            rate_inputs.append((k, int(np.searchsorted(kept, system.state_index(name)))))
        else:
            states = ", ".join(system.state_names[i] for i in kept)
            raise ParameterError(f"inputs = {name!r} is neither a parameter nor a state of this composition: choose "
                                 f"from {', '.join(system.param_names)} or {states}.")
    unknown = [name for name in outputs if name not in system.signal_names[1:]]
    if unknown:
        raise ParameterError(f"outputs = {unknown[0]!r} is not a signal of this composition: choose from "
                             f"{', '.join(system.signal_names[1:])}.")
    columns = np.array([system.signal_index(name) for name in outputs], dtype=np.int64)
    guard_names = [gd.name for gd in system.guard_list]

    def evaluate(xe: np.ndarray, pe: np.ndarray) -> np.ndarray | None:
        """``f`` and the outputs at ``(xe, pe)`` in the held modes, or None if the point is
        not strictly inside them (a guard <= 0)."""
        m, c = mode.copy(), mem.copy()
        mod.guards(time_s, xe, m, c, pe, g)
        if not (g[: system.n_guards] > 0.0).all():
            return None
        dx = np.zeros(system.n_states)
        mod.rhs(time_s, xe, m, c, pe, dx)
        row = np.zeros((1, system.n_signals))
        mod.record(time_s, xe, m, c, pe, row, 0)
        return np.concatenate([dx[kept], row[0, columns]])

    def refuse_on_guard(xe: np.ndarray, pe: np.ndarray) -> None:
        m, c = mode.copy(), mem.copy()
        mod.guards(time_s, xe, m, c, pe, g)
        k = int(np.argmin(g[: system.n_guards]))
        raise ParameterError(
            f"the operating point is not inside its modes ({', '.join(f'{n} {v!r}' for n, v in held.items())}): "
            f"guard {guard_names[k]!r} ({system.guard_list[k].description}) is {g[k]:.3g} within the difference "
            "stencil, where the right-hand side switches and has no Jacobian; move the point into a mode."
        )

    def derivative(i: int, of_params: bool) -> np.ndarray:
        """``d(f, y)/dv`` of state or parameter ``v`` (slot ``i``): central differences on the
        step ladder :data:`_FD_LADDER`, Richardson-extrapolated in pairs; for each entry the
        estimate nearest both its neighbours. Steps whose stencil leaves the modes are left
        out; if fewer than four are left, the point is on a guard."""
        point = p if of_params else x
        scale = (abs(point[i]) or 1.0) if of_params else max(abs(point[i]), system.state_scales[i])
        quotients: list[np.ndarray] = []
        for k in _FD_LADDER:
            h = _FD_STEP * scale * 2.0**k
            up, down = point.copy(), point.copy()
            up[i] += h
            down[i] -= h
            stencil = ((x, up), (x, down)) if of_params else ((up, p), (down, p))
            fu, fd = evaluate(*stencil[0]), evaluate(*stencil[1])
            if fu is None or fd is None:
                if len(quotients) < 4:
                    refuse_on_guard(*stencil[0 if fu is None else 1])
                break
            quotients.append((fu - fd) / (2 * h))
        q = np.array(quotients)
        extrapolated = (4 * q[:-1] - q[1:]) / 3
        middle = extrapolated[1:-1]
        spread = np.maximum(np.abs(middle - extrapolated[:-2]), np.abs(middle - extrapolated[2:]))
        best = 1 + np.argmin(spread, axis=0)
        return extrapolated[best, np.arange(q.shape[1])]

    at = evaluate(x, p)
    if at is None:
        refuse_on_guard(x, p)
    assert at is not None
    n, ni, no = kept.size, len(inputs), len(outputs)
    f0, y0 = at[:n], at[n:]
    a, b, cc, d = np.zeros((n, n)), np.zeros((n, ni)), np.zeros((no, n)), np.zeros((no, ni))
    for j, i in enumerate(kept):
        column = derivative(int(i), of_params=False)
        a[:, j], cc[:, j] = column[:n], column[n:]
    for k, i in param_inputs:
        column = derivative(i, of_params=True)
        b[:, k], d[:, k] = column[:n], column[n:]
    for k, j in rate_inputs:
        b[j, k] = 1.0
    if not all(np.isfinite(v).all() for v in (a, b, cc, d, f0, y0)):
        raise SimulationError(f"the Jacobians of {experiment!r} at this operating point are not finite.")
    names = [system.state_names[i] for i in kept]
    labels = [name.replace(".", "_") for name in inputs]  # python-control keeps "." for subsystem.signal
    model = ct.ss(a, b, cc, d, states=names, inputs=labels, outputs=list(outputs), name=experiment)
    u0 = {name: float(p[system.param_index(name)]) if name in system.param_names else 0.0 for name in inputs}
    return LinearComposition(
        model=model, state=dict(zip(names, (float(v) for v in x[kept]), strict=True)), inputs=u0,
        outputs=dict(zip(outputs, (float(v) for v in y0), strict=True)),
        drift=dict(zip(names, (float(v) for v in f0), strict=True)), modes=held,
    )


def to_nlsys(params: SystemParams, *, smoothing_rad_s: float = 1e-2) -> Any:
    """The nonlinear plant as a python-control ``nlsys``: drive voltage (V) in; electrode
    position (m) and velocity (m/s) out; states current, motor speed and angle, screw speed
    and angle. Dead zone, then saturation (edmsim's amplifier order), Coulomb + Stribeck
    friction and the optional guideway friction (``sgn(omega)`` smoothed as
    ``tanh(omega / smoothing_rad_s)`` at the motor, so there is no true stuck state: a stuck
    shaft creeps, unlike edmsim's mode-switched friction), the elastic, pushing-only backlash
    contact and the optional ram weight of edmsim, as one memoryless right-hand side for
    python-control's solvers."""
    ct = _import_control()
    mo, fr, dz, sat = checked_params(params).motor, params.friction, params.dead_zone, params.saturation
    if not isinstance(fr, FrictionParams):
        raise ParameterError(
            f"friction.kind = {fr.kind!r} is not allowed in to_nlsys: its memoryless plant has the Karnopp law only "
            "(friction.kind = 'karnopp'), as a law with a state of its own needs that state."
        )
    bl, d = params.backlash, params.drivetrain
    if not isinstance(bl, BacklashParams):
        raise ParameterError(
            f"backlash.kind = {bl.kind!r} is not allowed in to_nlsys: its memoryless plant has the elastic contact "
            "only (backlash.kind = 'elastic'), as a rigid contact's impacts reset its states."
        )
    r = d.lead_m / (2 * math.pi)
    jl = d.screw_inertia_kg_m2 + d.ram_mass_kg * r * r
    n, z0 = d.gear_ratio, params.experiment.initial_electrode_position_m
    tc = fr.coulomb_torque_nm if fr.enabled else 0.0
    ts = (fr.breakaway_torque_nm if fr.stiction_enabled else tc) if fr.enabled else 0.0
    stribeck = fr.enabled and fr.stiction_enabled and fr.stribeck_enabled
    stiffness, damping = bl.contact_stiffness_nm_per_rad, bl.contact_damping_nm_s_per_rad

    def friction(w: float) -> float:
        level = tc + (ts - tc) * math.exp(-((w / fr.stribeck_velocity_rad_s) ** 2)) if stribeck else tc
        return level * math.tanh(w / smoothing_rad_s)

    weight = d.ram_mass_kg * d.gravity_acceleration_m_s2 * r  # the ram's weight at the screw (vertical axis)

    def guideway(w: float) -> float:
        return d.guideway_friction_n * r * math.tanh(w / (smoothing_rad_s / n))

    def updfcn(t: float, x: np.ndarray, u: np.ndarray, params_: dict[str, Any] | None = None) -> np.ndarray:
        i, wm, thm, ws, ths = x
        v = float(u[0])
        if dz.enabled:  # the dead band on the amplifier's input, then its rail (as edmsim's amplifier)
            v = dead_zone(v, dz.half_width_v)
        if sat.enabled:
            v = min(max(v, -sat.voltage_limit_v), sat.voltage_limit_v)
        di = (v - mo.armature_resistance_ohm * i - mo.back_emf_constant_v_s_per_rad * wm) / mo.armature_inductance_h
        if bl.enabled:
            phi, dphi = thm / n - ths, wm / n - ws
            if phi > bl.half_width_rad:
                tcont = max(stiffness * (phi - bl.half_width_rad) + damping * dphi, 0.0)
            elif phi < -bl.half_width_rad:
                tcont = min(stiffness * (phi + bl.half_width_rad) + damping * dphi, 0.0)
            else:
                tcont = 0.0
            dwm = (
                mo.torque_constant_nm_per_a * i - mo.viscous_friction_nm_s_per_rad * wm - friction(wm) - tcont / n
            ) / mo.rotor_inertia_kg_m2
            dws = (tcont - d.screw_viscous_friction_nm_s_per_rad * ws - guideway(ws) + weight) / jl
        else:
            jeq = mo.rotor_inertia_kg_m2 + jl / n**2
            beq = mo.viscous_friction_nm_s_per_rad + d.screw_viscous_friction_nm_s_per_rad / n**2
            load = (weight - guideway(wm / n)) / n  # the ram's weight and guideway, through the gear
            dwm = (mo.torque_constant_nm_per_a * i - beq * wm - friction(wm) + load) / jeq
            dws = dwm / n
        return np.array([di, dwm, wm, dws, ws])

    def outfcn(t: float, x: np.ndarray, u: np.ndarray, params_: dict[str, Any] | None = None) -> np.ndarray:
        return np.array([z0 - r * x[4], -r * x[3]])

    return ct.nlsys(updfcn, outfcn, inputs=["u"], outputs=["z", "v"],
                    states=["current", "motor_speed", "motor_angle", "screw_speed", "screw_angle"],
                    name="edm_servo_plant")


# --- describing functions ------------------------------------------------------------------------------
def _base_class() -> type:
    return _import_control().DescribingFunctionNonlinearity


class DeadZoneNonlinearity:
    """Dead zone of half width ``d`` and slope 1 (Fig. 5), for python-control:

    .. math:: N(A) = 1 - \\frac{2}{\\pi}\\left(\\arcsin\\frac{d}{A}
       + \\frac{d}{A}\\sqrt{1 - \\frac{d^2}{A^2}}\\right), \\quad A > d
    """

    def __new__(cls, half_width: float) -> Any:
        base = _base_class()

        class _DeadZone(base):  # type: ignore[misc, valid-type]  # python-control's class, imported lazily
            def __init__(self, d: float) -> None:
                super().__init__()
                self.d = float(d)

            def __call__(self, x: float) -> float:
                return dead_zone(float(x), self.d)

            def describing_function(self, amplitude: float) -> complex:
                if amplitude <= self.d:
                    return 0.0
                q = self.d / amplitude
                return 1.0 - 2.0 / math.pi * (math.asin(q) + q * math.sqrt(1.0 - q * q))

        return _DeadZone(half_width)


class FrictionNonlinearity:
    """Coulomb friction with a Stribeck peak as a function of speed,
    ``T(w) = sgn(w) (T_C + (T_S - T_C) exp(-(w/w_s)^2))``, for python-control. With Dawson's
    integral ``F`` (``scipy.special.dawsn``):

    .. math:: N(A) = \\frac{4}{\\pi A}\\left(T_C + (T_S - T_C)\\frac{w_s}{A} F\\!\\left(\\frac{A}{w_s}\\right)\\right)
    """

    def __new__(cls, coulomb_nm: float, breakaway_nm: float, stribeck_rad_s: float) -> Any:
        base = _base_class()

        class _Friction(base):  # type: ignore[misc, valid-type]  # python-control's class, imported lazily
            def __init__(self) -> None:
                super().__init__()
                self.tc, self.ts, self.ws = float(coulomb_nm), float(breakaway_nm), float(stribeck_rad_s)

            def __call__(self, w: float) -> float:
                w = float(w)
                return math.copysign(self.tc + (self.ts - self.tc) * math.exp(-((w / self.ws) ** 2)), w) if w else 0.0

            def describing_function(self, amplitude: float) -> complex:
                from scipy.special import dawsn

                a = amplitude / self.ws
                return 4.0 / (math.pi * amplitude) * (self.tc + (self.ts - self.tc) * dawsn(a) / a)

        return _Friction()


class BacklashNonlinearity:
    """Ideal backlash of half width ``b`` (Fig. 6b: the output follows the input only in
    contact, a loop of width 2b), for python-control. For ``A > b``:

    .. math:: N(A) = \\frac{1}{\\pi}\\left(\\frac{\\pi}{2} + \\arcsin(1 - \\tfrac{2b}{A})
       + 2(1 - \\tfrac{2b}{A})\\sqrt{\\tfrac{b}{A}(1 - \\tfrac{b}{A})}\\right)
       - j\\,\\frac{4b}{\\pi A}\\left(1 - \\frac{b}{A}\\right)
    """

    def __new__(cls, half_width: float) -> Any:
        base = _base_class()

        class _Backlash(base):  # type: ignore[misc, valid-type]  # python-control's class, imported lazily
            def __init__(self, b: float) -> None:
                super().__init__()
                self.b, self.y = float(b), 0.0

            def _isstatic(self) -> bool:
                return False

            def __call__(self, x: float) -> float:
                self.y = backlash_play(float(x), self.y, self.b)
                return self.y

            def describing_function(self, amplitude: float) -> complex:
                if amplitude <= self.b:
                    return 0.0
                q = self.b / amplitude
                real = (math.pi / 2 + math.asin(1 - 2 * q) + 2 * (1 - 2 * q) * math.sqrt(q * (1 - q))) / math.pi
                return complex(real, -4 * q * (1 - q) / math.pi)

        return _Backlash(half_width)


@dataclass(frozen=True)
class LimitCycle:
    """A limit cycle: amplitude of the backlash input ``theta_m / n`` (rad) and frequency."""

    amplitude_rad: float
    frequency_hz: float


@dataclass(frozen=True)
class LimitCycleReport:
    """Describing-function prediction against a long edmsim run (the spectrum of its tail).
    The errors are relative, for the predicted cycle nearest the simulated frequency."""

    predicted: tuple[LimitCycle, ...]
    simulated: LimitCycle | None
    frequency_error: float | None
    amplitude_error: float | None
    note: str


def _backlash_loop(p: SystemParams) -> Any:
    """``H(s) = r C(s) M(s) / n``: from the backlash output (screw angle) around the
    position loop to its input (motor angle / n), in the convention ``1 + H N = 0``."""
    ct = _import_control()
    lin = linearize(p.with_values({"backlash.enabled": False}))
    r = p.drivetrain.lead_m / (2 * math.pi)
    m_angle = ct.ss(lin.plant.A, lin.plant.B, [[0.0, 0.0, 1.0]], 0.0)  # voltage -> motor angle
    return ct.tf(r / p.drivetrain.gear_ratio, 1) * lin.controller_tf * ct.ss2tf(m_angle)


def predict_limit_cycles(params: SystemParams, *, duration_s: float = 2.0) -> LimitCycleReport:
    """Limit cycles of the position loop caused by the backlash.

    Prediction: ``1 + H(jw) N(A) = 0`` with the ideal backlash's describing function and
    ``H`` of :func:`_backlash_loop`, with friction, dead zone and saturation off (the DF
    treats one nonlinearity). Simulation: the same plant in edmsim for ``duration_s``; the
    cycle is read off the last half of the run (the amplitude of ``theta_m / n`` about its
    mean and the strongest line of its spectrum). The DF sees a massless, rigid backlash;
    edmsim's screw and ram keep their inertia and coast inside the gap, so the two can
    differ, and a cycle the DF does not predict is reported as such."""
    import warnings

    from edmsim.simulation.experiments import simulate

    ct = _import_control()
    p = checked_params(params).with_values({"friction.enabled": False, "dead_zone.enabled": False,
                                      "saturation.enabled": False})
    if not p.backlash.enabled or p.backlash.half_width_rad == 0.0:
        return LimitCycleReport((), None, None, None, "no backlash: no backlash limit cycle to predict.")
    b = p.backlash.half_width_rad
    with warnings.catch_warnings():  # python-control warns when it cannot refine a crossing; those are dropped below
        warnings.simplefilter("ignore", UserWarning)
        response = ct.describing_function_response(
            _backlash_loop(p), BacklashNonlinearity(b), np.geomspace(1.001 * b, 1e3 * b, 400),
            omega=np.geomspace(1e-1, 1e5, 4000),
        )
    predicted = tuple(LimitCycle(float(a), float(w) / (2 * math.pi))
                      for a, w in response.intersections if b < a < 1e3 * b and w > 0)
    interval = 2e-5
    run = simulate(p.with_values({"experiment.servo_duration_s": duration_s, "solver.output_interval_s": interval}),
                   "servo", "nonlinear")
    tail = run.time_s >= 0.5 * duration_s
    angle = run["motor_angle_rad"][tail] / p.drivetrain.gear_ratio
    swing = 0.5 * float(np.ptp(angle))
    simulated = None
    if swing > 0.05 * b:
        spectrum = np.abs(np.fft.rfft(angle - angle.mean()))
        freqs = np.fft.rfftfreq(angle.size, interval)
        simulated = LimitCycle(swing, float(freqs[1 + np.argmax(spectrum[1:])]))
    if not predicted:
        note = ("no prediction: H(jw) does not meet -1/N(A) for the ideal backlash"
                + (f", yet the run cycles at {simulated.frequency_hz:.3g} Hz (the coasting load the DF leaves out)."
                   if simulated else ", and the run settles."))
        return LimitCycleReport((), simulated, None, None, note)
    if simulated is None:
        return LimitCycleReport(predicted, None, None, None, "predicted, but the run settles (no cycle in its tail).")
    nearest = min(predicted, key=lambda c: abs(math.log(c.frequency_hz / simulated.frequency_hz)))
    f_err = nearest.frequency_hz / simulated.frequency_hz - 1.0
    a_err = nearest.amplitude_rad / simulated.amplitude_rad - 1.0
    return LimitCycleReport(predicted, simulated, f_err, a_err,
                            f"predicted {nearest.frequency_hz:.3g} Hz, simulated {simulated.frequency_hz:.3g} Hz "
                            f"({100 * f_err:+.0f} %); amplitude {100 * a_err:+.0f} %.")
