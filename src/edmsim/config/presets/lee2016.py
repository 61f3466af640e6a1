"""Preset ``lee2016``: the structure of Lee, Yahya, Khamis & Samion (2016), with values.

Lee et al., "Nonlinear Servomotor in Single Pulse Simulation of Electrical Discharge
Machining System Modeling", IJEECS 1(2), 319-328, 2016. The paper's numeric tables did not
survive (MODEL.md, "What is not known"), so every value below says where it comes from:

* **paper**: the value is in the surviving text.
* **CTMS**: Control Tutorials for MATLAB and Simulink, "DC Motor Position: System
  Modeling" (Messner & Tilbury, University of Michigan), the documented starting point in
  MODEL.md.
* **EDM literature**: the generator ranges quoted in MODEL.md (open voltage 80-300 V, arc
  voltage 20-25 V, t_on and t_off 1-1000 us, gap current 1-50 A, gaps 10-50 um).
* **chosen**: no source gives the value; the reason is stated.

Motor (eqs. 1-2)
    R = 4 ohm, Kt = Ke = 0.0274, J = 3.2284e-6 kg m^2, B = 3.5077e-6 N m s: CTMS.
    L = 2.75e-4 H: chosen. CTMS gives 2.75e-6 H (an electrical time constant of 0.69 us),
    about 100x below the 0.1-1 mH of small PMDC servos of this resistance; 0.275 mH gives
    L/R = 69 us, inside that range, and keeps the model from needlessly stiff.
Friction (eq. 3)
    Coulomb 2.0e-3 N m: chosen, 1.2 % of the 0.164 N m stall torque at 24 V (a no-load
    current of 73 mA). Breakaway 3.0e-3 N m: chosen, 1.5x Coulomb, a common stiction
    ratio. Stribeck speed 5 rad/s: chosen, 0.6 % of the 876 rad/s no-load speed.
Dead zone (Fig. 5)
    0.3 V: chosen, about 1 % of the 24 V supply, a typical PWM amplifier dead band. It acts
    on the amplifier's input, before the rail (the controllers' limit is 24.3 V).
Saturation
    24 V: chosen, the supply of a small servo amplifier; it limits the terminal voltage.
Backlash (Fig. 6b)
    half width 1.75e-3 rad at the screw (0.2 deg and 2.8 um of electrode travel in total):
    chosen, typical of a commercial spur gear pair. Contact stiffness 1e3 N m/rad: chosen,
    a gear-mesh resonance near 1.2 kHz. Damping 0.4 N m s/rad: chosen, a damping ratio of
    about 1.5 of that mesh mode (reduced inertia 1.7e-5 kg m^2): a well-damped mesh, so each
    run has only a few tooth impacts. Published mesh damping ratios are lower (a few
    percent to about 0.2): with c = 0.013 (ratio 0.05) the gear rattles, with about a
    thousand impacts in 0.5 s, and the nonlinear steady-state errors change (servo
    -0.6 um instead of +3.1 um, EDM -2.2 um instead of -5.7 um). Sweep
    ``backlash.contact_damping_nm_s_per_rad`` to study it.
Drivetrain (section 2.2.2, Fig. 6a)
    gear ratio 10, lead 5 mm: chosen, a 5 mm ball screw with a 10:1 reduction gives
    70 mm/s at no-load speed, the tens of mm/s of real EDM axes (MODEL.md).
    Screw inertia 1.5e-5 kg m^2: a steel screw of 16 mm diameter and 0.3 m length
    (0.5 rho pi r^4 L). Screw viscous friction 1e-4 N m s/rad: chosen (bearings and nut).
    Ram mass 5 kg: chosen, a small die-sinking quill with electrode holder. Its weight
    and a guideway friction are off (gravity 0, guideway 0 N): the paper's model has
    neither, and its results are to stay comparable; see docs/guide/model.md for what
    a vertical axis changes.
Controller (eq. 4)
    Gains tuned on the *linear* model, as the paper did (chosen by a grid search over the
    linear servo and EDM runs): Kp = 2e5 V/m and Kd = 4e3 V s/m give a 2 % settling time of
    about 80 ms (servo) and 35 ms (EDM) with under 1 % overshoot; Ki = 2e4 V/(m s) removes
    the remaining error slowly; a larger Ki winds up during the 260 um approach and drives
    the electrode into the workpiece. The EDM approach speed is limited by the gap voltage
    saturating at V_max beyond about 35 um: the electrode must be slow enough to stop in the
    last 15 um. Derivative filter 0.5 ms: chosen.
EDM process (eqs. 5-7)
    eq. (6): 1.04e25, 6.57 with delta in m and t_d in s: paper. Reference ignition delay
    2 us (21.13 um): paper. Open-circuit 120 V, arc 25 V, 10 A, t_on = t_off = 10 us: EDM
    literature, mid-range. Short-circuit voltage 0 V: chosen (MODEL.md: "near zero").
    C = 1 (dimensionless) and alpha = 1.47e-12 m^3/J: chosen, 10 mm^3/min at the
    reference gap, typical of 10 A roughing. Electrode area 1 cm^2: chosen.
    Control gain Kc: chosen as ``1 / (dVg/d delta)`` at the reference gap, so that the
    PID tuned on the position loop sees the same loop gain in the EDM loop near the
    reference (``edmsim.matched_control_gain_m_per_v``). It is a fixed value: a file or
    ``with_values`` that changes the process values keeps it, unless it sets it too.
    Gap-voltage averaging filter 0.2 ms: chosen, about ten pulse periods; the paper's
    "average gap voltage" implies an average, and without it each short circuit steps the
    measured voltage and kicks the derivative term. Electrode wear ratio 0: chosen, the
    paper models no wear (the parameter's typical values, by polarity and material pair, are
    in ``edmsim params --explain process.wear_ratio``).
Pulse-level process (``process.model = "pulse"``, not the paper's: it is averaged)
    Model "average" (eqs. 5-7): paper. Window 0.1 ms: chosen, about five pulse periods
    and half the sensor filter, so the servo sees a smooth voltage while each window holds
    only a few pulses. Seed 0: chosen. Exponential ignition delay: the statistical time
    lag of breakdown (von Laue 1925; Kunieda et al., "Advancing EDM through fundamental
    insight into the process", CIRP Annals 54(2), 2005); the Weibull shape 2 when
    ``delay_law = "weibull"``: chosen, inside the shapes that IEC 62539 reports for
    breakdown times. Open timeout 1 ms: chosen, 100 on-times. Crater-volume CV 0.3:
    chosen. Deionisation time 2 us (a clean gap arcs with probability exp(-10/2) = 0.7 %):
    chosen, plasma channels deionise in a few us. Arc removal 0.5: chosen. Flushing time
    5 ms at the reference gap: chosen, side flushing of a 1 cm^2 face. Debris fractions
    4e-3 (delay halved), 4e-3 (arcs), 0.04 (bridges): chosen so that the steady debris of
    10 mm^3/min roughing (about 4e-4 of the gap volume) gives about a tenth of arcs and a
    few percent of shorts, the ratios of stable roughing. Thresholds 1 A (open), 10 V
    (short, below the 25 V burning voltage), 50 ns (arc delay): chosen. The two other delay
    laws, off by default: ``"sparc"`` has no parameters (its median is SPARC's quadratic in
    the gap); ``"weibull_mixture"`` splits at the critical gap 9 um (Esteves et al., JMMP
    7(5), 177, 2023: 8-10 um in wire EDM), over 1 um, with a fast regime of shape 1 and a
    tenth of eq. (6)'s mean (chosen: the source gives no values for these).
Servo motions
    Off: the paper has none. Jump 0.2 mm every 0.5 s at 20 mm/s and a 20 um retract when
    half a window is short circuit: chosen, typical of die-sinking generators.
Solver
    rtol 1e-8, atol 1e-9 (relative to the state scales): chosen; on the 0.2 s closed-loop
    servo it costs about 10 % more than 1e-6, and its largest electrode-position error
    against a tight reference is 0.013 nm against 0.015 nm at 1e-6 (the error near located
    switches dominates there), 0.050 nm for SciPy's LSODA at 1e-6 (benchmarks/bench_peers.py).
    Largest step 0.1 s: chosen; guards are checked inside each step, so the cap only bounds
    the output rows a batch variant holds (0.1 s / 20 us = 5000 more). Method "auto": stiff
    phases (a stuck motor, where R/L = 1.45e4 /s and the gear contact hold Dormand-Prince at
    its stability limit) go on with Rodas4.
Experiments (section 3)
    start at 280 um: paper. Servo target 21.13 um: paper (the reference gap). Open-loop
    step 12 V: chosen, half the supply. Durations 0.1 s (open loop) and 0.5 s: chosen; the
    linear runs settle well within them, the nonlinear servo does not: at 0.5 s its motor
    still creeps at 0.21 rad/s (3.06 um from the target) and it sticks only at 0.568 s, 3.00 um
    from the target, so its "steady-state error" is the error at the end of the run, not of a
    steady state. Output every 20 us: chosen, fine enough for every metric.
"""

from __future__ import annotations

from edmsim.components.controllers.pid import PIDParams
from edmsim.components.process.equations import gap_voltage_slope_v_per_m
from edmsim.config.blocks import (
    BacklashParams,
    DeadZoneParams,
    DrivetrainParams,
    ExperimentParams,
    FrictionParams,
    MotionParams,
    MotorParams,
    ProcessParams,
    PulseParams,
    SaturationParams,
    SolverParams,
    SystemParams,
)

__all__ = ["lee2016"]

_BREAKDOWN_COEFFICIENT = 1.04e25  # paper, eq. (6)
_BREAKDOWN_EXPONENT = 6.57  # paper, eq. (6)
_REFERENCE_DELAY_S = 2.0e-6  # paper, Fig. 12
_OPEN_V, _ARC_V, _ON_S, _OFF_S = 120.0, 25.0, 10e-6, 10e-6  # EDM literature
_MATCHING_SLOPE_V_PER_M = gap_voltage_slope_v_per_m(
    _REFERENCE_DELAY_S, _BREAKDOWN_COEFFICIENT, _BREAKDOWN_EXPONENT, _OPEN_V, _ARC_V, _ON_S, _OFF_S
)  # dVg/d delta at the reference gap; Kc is its inverse (see matched_control_gain_m_per_v)


def lee2016() -> SystemParams:
    """The ``lee2016`` preset (nonlinear model; ``.linear()`` gives the linear one)."""
    return SystemParams(
        motor=MotorParams(
            armature_resistance_ohm=4.0,
            armature_inductance_h=2.75e-4,
            torque_constant_nm_per_a=0.0274,
            back_emf_constant_v_s_per_rad=0.0274,
            rotor_inertia_kg_m2=3.2284e-6,
            viscous_friction_nm_s_per_rad=3.5077e-6,
        ),
        friction=FrictionParams(
            enabled=True,
            coulomb_torque_nm=2.0e-3,
            stiction_enabled=True,
            breakaway_torque_nm=3.0e-3,
            stribeck_enabled=True,
            stribeck_velocity_rad_s=5.0,
        ),
        dead_zone=DeadZoneParams(enabled=True, half_width_v=0.3),
        saturation=SaturationParams(enabled=True, voltage_limit_v=24.0),
        backlash=BacklashParams(
            enabled=True,
            half_width_rad=1.75e-3,
            contact_stiffness_nm_per_rad=1.0e3,
            contact_damping_nm_s_per_rad=0.4,
        ),
        drivetrain=DrivetrainParams(
            gear_ratio=10.0,
            screw_inertia_kg_m2=1.5e-5,
            screw_viscous_friction_nm_s_per_rad=1.0e-4,
            lead_m=5.0e-3,
            ram_mass_kg=5.0,
            gravity_acceleration_m_s2=0.0,
            guideway_friction_n=0.0,
        ),
        controller=PIDParams(
            kp_v_per_m=2.0e5,
            ki_v_per_m_s=2.0e4,
            kd_v_s_per_m=4.0e3,
            derivative_filter_time_s=5.0e-4,
            sample_period_s=0.0,
        ),
        process=ProcessParams(
            open_circuit_voltage_v=_OPEN_V,
            arc_voltage_v=_ARC_V,
            short_circuit_voltage_v=0.0,
            gap_current_a=10.0,
            pulse_on_time_s=_ON_S,
            pulse_off_time_s=_OFF_S,
            removal_constant=1.0,
            material_factor_m3_per_j=1.47e-12,
            electrode_area_m2=1.0e-4,
            breakdown_coefficient=_BREAKDOWN_COEFFICIENT,
            breakdown_exponent=_BREAKDOWN_EXPONENT,
            reference_ignition_delay_s=_REFERENCE_DELAY_S,
            control_gain_m_per_v=float(f"{1.0 / _MATCHING_SLOPE_V_PER_M:.4g}"),
            sparking_frequency="ignition_delay",
            voltage_filter_time_s=2.0e-4,
            model="average",
            wear_ratio=0.0,
        ),
        pulse=PulseParams(
            window_s=1.0e-4,
            seed=0,
            delay_law="exponential",
            weibull_shape=2.0,
            open_timeout_s=1.0e-3,
            crater_cv=0.3,
            arcs_enabled=True,
            deionisation_time_s=2.0e-6,
            arc_removal_fraction=0.5,
            debris_enabled=True,
            flushing_time_s=5.0e-3,
            debris_delay_fraction=4.0e-3,
            debris_arc_fraction=4.0e-3,
            debris_bridge_fraction=4.0e-2,
            open_current_threshold_a=1.0,
            short_voltage_threshold_v=10.0,
            arc_delay_threshold_s=5.0e-8,
            mixture_critical_gap_m=9.0e-6,
            mixture_transition_gap_m=1.0e-6,
            mixture_fast_shape=1.0,
            mixture_fast_delay_fraction=0.1,
        ),
        motions=MotionParams(
            jump_enabled=False,
            jump_height_m=2.0e-4,
            jump_period_s=0.5,
            jump_speed_m_s=0.02,
            short_retract_enabled=False,
            short_retract_height_m=2.0e-5,
            short_retract_fraction=0.5,
        ),
        experiment=ExperimentParams(
            open_loop_voltage_v=12.0,
            open_loop_duration_s=0.1,
            servo_duration_s=0.5,
            edm_duration_s=0.5,
            initial_electrode_position_m=280e-6,
            servo_target_position_m=21.13e-6,
        ),
        solver=SolverParams(
            rtol=1e-8, atol=1e-9, max_step_s=0.1, output_interval_s=2e-5, max_steps=2_000_000, method="auto",
        ),
    )
