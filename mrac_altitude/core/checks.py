"""
Checks that refuse a bad design before it flies: each names the check it fails.

``check_loop`` is the one entry point (``make_design``, the nodes' on-set
callbacks and the ``design`` tool call it); each check also stands alone:

* ``baseline gain sign`` and ``baseline on the nominal plant``
  (``core.design.check_baseline``): the baseline alone flies the nominal
  vehicle, continuous and sampled at the running rate.
* ``reference-model thrust`` (``check_reference_thrust``): with adaptation on,
  the baseline settles where the reference model is at rest, u_b = (k1_z h +
  offset) / K2 (N, up) at altitude h; the thesis's reference model (offset 0,
  a spring towards z = 0) asks 60.4 N per metre of the 1.51 kg design, the
  nominal one (K1 = 0, offset m_nom g) the nominal hover thrust at every
  altitude.  That thrust must lie within the vehicle's thrust limits at every
  requested setpoint, or the baseline clamps and the adaptive term fights it.
* ``robust-law bounds`` (``check_robust_bounds``): the robust law's
  ``adaptive_thrust_limit`` must reach the u_a that the stated uncertainty
  needs, |T - u_b| at every mass of the stated range with |d| up to
  ``max_disturbance`` (T = m g -+ d within the thrust limits).
"""

from typing import Iterable, Optional, Sequence, Tuple

import numpy as np

from .adaptive_law import RobustConfig
from .design import check_baseline, check_rate, Design, DesignError, GRAVITY
from .models import reference_input_offset

CHECK_REFERENCE_THRUST = 'reference-model thrust'
CHECK_ROBUST_BOUNDS = 'robust-law bounds'
DEFAULT_CHECK_SETPOINTS = (1.0,)
"""Altitudes (m, up) checked where the setpoint is not known (the augmenter node)."""


def reference_equilibrium_thrust(design: Design, reference_model: str, altitude):
    """
    Baseline thrust u_b (N, up) at which the reference model rests at ``altitude`` (m, up).

    (k1_z h + offset) / K2, offset = m_nom g for ``nominal``, 0 for ``thesis``;
    float or array like ``altitude``.
    """
    offset = reference_input_offset(reference_model, design)
    return (design.k1[0] * np.asarray(altitude, dtype=float) + offset) / design.k2


def usable_setpoints(design: Design, reference_model: str,
                     thrust_limits: Tuple[float, float]) -> Tuple[float, float]:
    """Altitudes (m, up) whose reference-model thrust lies within the limits (N, up)."""
    lo, hi = (float(v) for v in thrust_limits)
    offset = reference_input_offset(reference_model, design)
    slope = design.k1[0] / design.k2
    if slope == 0.0:
        inside = lo <= offset / design.k2 <= hi
        return (-np.inf, np.inf) if inside else (np.nan, np.nan)
    ends = sorted(((lo * design.k2 - offset) / design.k1[0],
                   (hi * design.k2 - offset) / design.k1[0]))
    return float(ends[0]), float(ends[1])


def check_reference_thrust(design: Design, reference_model: str, setpoints: Iterable[float],
                           thrust_limits: Tuple[float, float]) -> None:
    """Refuse setpoints (m, up) whose reference-model thrust is outside the limits (N, up)."""
    lo, hi = (float(v) for v in thrust_limits)
    for h in setpoints:
        thrust = float(reference_equilibrium_thrust(design, reference_model, h))
        if not lo <= thrust <= hi:
            a, b = usable_setpoints(design, reference_model, (lo, hi))
            raise DesignError(
                f"check '{CHECK_REFERENCE_THRUST}': with reference_model {reference_model!r} "
                f'the baseline settles at u_b = {thrust:.4g} N up at the setpoint {h:g} m, '
                f'outside the thrust limits [{lo:g}, {hi:g}] N (usable setpoints '
                f'{a:.3g} .. {b:.3g} m); use reference_model nominal')


def needed_adaptive_thrust(design: Design, reference_model: str, setpoints: Iterable[float],
                           mass_range: Sequence[float], max_disturbance: float,
                           thrust_limits: Tuple[float, float]) -> float:
    """
    Largest |u_a| (N) the stated uncertainty needs at rest at the setpoints (m, up).

    |T - u_b|, T = m g -+ d (clipped to the thrust limits: beyond them no u_a helps)
    at both ends of the mass range (kg) and d = +-max_disturbance (N), u_b the
    reference-model thrust (``reference_equilibrium_thrust``).
    """
    lo, hi = (float(v) for v in thrust_limits)
    u_b = np.atleast_1d(reference_equilibrium_thrust(design, reference_model, list(setpoints)))
    totals = np.clip([m * GRAVITY + s * max_disturbance for m in mass_range for s in (-1, 1)],
                     lo, hi)
    return float(np.max(np.abs(totals[:, None] - u_b[None, :]))) if u_b.size else 0.0


def check_robust_bounds(design: Design, robust: RobustConfig, reference_model: str,
                        setpoints: Iterable[float] = DEFAULT_CHECK_SETPOINTS,
                        thrust_limits: Optional[Tuple[float, float]] = None) -> None:
    """
    Refuse robust-law bounds that cannot hold the stated mass range and disturbance.

    ``robust.thrust_limits`` are in the augmenter's input frame (shifted by the
    reference model's offset); ``thrust_limits`` (N, up) are the vehicle's,
    default those shifted back.
    """
    offset = reference_input_offset(reference_model, design)
    if thrust_limits is None:
        thrust_limits = (robust.thrust_limits[0] + offset, robust.thrust_limits[1] + offset)
    masses = robust.mass_range_for(design)
    needed = needed_adaptive_thrust(design, reference_model, setpoints, masses,
                                    robust.max_disturbance, thrust_limits)
    if needed > robust.adaptive_thrust_limit:
        raise DesignError(
            f"check '{CHECK_ROBUST_BOUNDS}': adaptive_thrust_limit "
            f'{robust.adaptive_thrust_limit:g} N is below the {needed:.4g} N of u_a that a mass '
            f'of {masses[0]:g} .. {masses[1]:g} kg and |d| <= {robust.max_disturbance:g} N '
            f'need with reference_model {reference_model!r}')


def check_loop(design: Design, rate_hz: Optional[float] = None,
               reference_model: Optional[str] = None,
               setpoints: Iterable[float] = DEFAULT_CHECK_SETPOINTS,
               thrust_limits: Optional[Tuple[float, float]] = None,
               robust: Optional[RobustConfig] = None) -> None:
    """
    Run every check whose inputs are given; DesignError naming the first that fails.

    Always the baseline on the nominal vehicle (sampled at ``rate_hz`` when given,
    with ``check_rate``); with ``reference_model`` and ``thrust_limits`` (N, up)
    the reference-model thrust at ``setpoints`` (m, up); with ``reference_model``
    and ``robust`` the robust-law bounds.
    """
    if rate_hz is None:
        check_baseline(design)
    else:
        check_rate(design, rate_hz)
    setpoints = [float(h) for h in setpoints]
    if reference_model is not None and thrust_limits is not None:
        check_reference_thrust(design, reference_model, setpoints, thrust_limits)
    if reference_model is not None and robust is not None:
        check_robust_bounds(design, robust, reference_model, setpoints, thrust_limits)
