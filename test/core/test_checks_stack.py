"""Checks that refuse a bad design (core.checks) and the public ControllerStack."""

from mrac_altitude import core
from mrac_altitude.core import ControllerStack, DesignError, make_design
from mrac_altitude.core.adaptive_law import RobustConfig
from mrac_altitude.core.checks import (check_loop, check_reference_thrust, check_robust_bounds,
                                       usable_setpoints)
from mrac_altitude.core.models import make_scenario_plant, plant_step
from mrac_altitude.core.scenario import load_scenario
from mrac_altitude.core.simulation import simulate
from mrac_altitude.ros.paths import share_file
import numpy as np
import pytest


def test_unscaled_k1_on_a_light_vehicle_is_refused_naming_the_gain_sign():
    # The thesis's K1 on a 0.5 kg vehicle places Kt = [114.6, -3.64, 500].
    with pytest.raises(DesignError, match="check 'baseline gain sign'.*k_w"):
        make_design(nominal_mass=0.5)
    assert make_design(nominal_mass=0.5, k1=(20.0, 7.0)).Kt[1] > 0.0


def test_baseline_unstable_on_the_nominal_plant_is_refused():
    # Positive gains but k_w k_z < k_r m_nom: Hurwitz on the reference model, not the vehicle.
    with pytest.raises(DesignError, match="check 'baseline on the nominal plant'"):
        make_design(baseline_gains=(10.0, 1.0, 1000.0), k1=(200.0, 50.0))


def test_sampled_baseline_on_the_nominal_plant_is_checked_at_the_rate():
    design = make_design()
    core.check_rate(design, 250.0)
    with pytest.raises(DesignError, match='Hz'):
        core.check_rate(design, 5.0)


def test_thesis_reference_model_bounds_the_setpoints_by_the_thrust():
    design = make_design()
    limits = (0.6, 79.35)                # the nonlinear vehicle's rotors
    check_reference_thrust(design, 'thesis', [0.5, 1.0, 1.3], limits)
    with pytest.raises(DesignError, match="check 'reference-model thrust'.*1.5 m"):
        check_reference_thrust(design, 'thesis', [1.5], limits)
    lo, hi = usable_setpoints(design, 'thesis', limits)
    assert hi == pytest.approx(79.35 / 60.4)
    nominal = make_design(k1=(0.0, 0.0))
    check_reference_thrust(nominal, 'nominal', [0.5, 20.0, 200.0], limits)
    assert usable_setpoints(nominal, 'nominal', limits) == (-np.inf, np.inf)


def test_robust_bounds_too_small_for_the_stated_uncertainty_are_refused():
    design = make_design()
    robust = RobustConfig(thrust_limits=(0.0, 1000.0))
    check_robust_bounds(design, robust, 'thesis')
    small = RobustConfig(thrust_limits=(0.0, 1000.0), adaptive_thrust_limit=20.0)
    with pytest.raises(DesignError, match="check 'robust-law bounds'"):
        check_robust_bounds(design, small, 'thesis')
    with pytest.raises(DesignError, match="check 'robust-law bounds'"):
        check_loop(design, 250.0, 'thesis', robust=small)


def test_core_exports_the_stack_and_the_checks():
    for name in ('ControllerStack', 'check_rate', 'check_loop', 'check_baseline'):
        assert name in core.__all__


def test_stack_around_the_plant_reproduces_simulate_sample_for_sample():
    scenario = load_scenario(share_file('config', 'scenarios', 'thesis.yaml'))
    flown = simulate(scenario)
    stack = ControllerStack(make_design(), 'thesis', rate_hz=scenario.rate_hz)
    plant = make_scenario_plant(scenario.models, scenario.mass, scenario.disturbance)
    applied = None
    z = np.empty(scenario.num_samples)
    for k in range(scenario.num_samples):
        z[k] = plant.x[0]
        out = stack.step(-plant.x[0], -plant.x[1], scenario.setpoint(k * scenario.sample_time),
                         scenario.sample_time, applied)
        applied = -plant_step(plant, -out.thrust, 0.0, scenario.sample_time)
        assert out.thrust == pytest.approx(out.thrust_baseline + out.thrust_adaptive)
    np.testing.assert_array_equal(z, flown.x[:, 0])


def test_stack_refuses_a_setpoint_the_thrust_cannot_hold_and_bad_input():
    with pytest.raises(DesignError, match='reference-model thrust'):
        ControllerStack(make_design(), 'thesis', thrust_limits=(0.6, 79.35), setpoints=[2.0])
    stack = ControllerStack(make_design(), 'thesis')
    with pytest.raises(ValueError, match='finite'):
        stack.step(float('nan'), 0.0, 1.0, 0.004)


def test_thrust_curve_maps_newtons_to_a_normalised_command_and_back():
    from mrac_altitude.core import ThrustCurve
    curve = ThrustCurve(max_thrust=20.0, factor=0.3)
    u = np.linspace(0.0, 1.0, 11)
    np.testing.assert_allclose(curve.command(curve.thrust(u)), u, atol=1e-12)
    assert curve.thrust(1.0) == pytest.approx(20.0)
    assert curve.command(25.0) == 1.0 and curve.command(-1.0) == 0.0
    assert ThrustCurve(20.0).command(5.0) == pytest.approx(0.25)
    with pytest.raises(ValueError, match='THR_MDL_FAC'):
        ThrustCurve(20.0, factor=1.5)
    stack = ControllerStack(make_design(), 'thesis', thrust_curve=ThrustCurve(1000.0, 0.5))
    out = stack.step(1.0, 0.0, 1.0, 0.004)
    assert out.thrust_normalised == pytest.approx(ThrustCurve(1000.0, 0.5).command(out.thrust))
