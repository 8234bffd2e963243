"""Figures of flights (ENU columns), mirroring the thesis's figures 4.3-4.6, 4.9-4.12."""

from pathlib import Path
from typing import List, Mapping

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

Flights = Mapping[str, Mapping[str, np.ndarray]]


def _has(cols: Mapping[str, np.ndarray], name: str) -> bool:
    v = cols.get(name)
    return v is not None and np.size(v) > 0 and bool(np.any(np.isfinite(v)))


def _altitude(ax, flights: Flights) -> None:
    first = True
    for label, c in flights.items():
        ax.plot(c['t'], c['altitude'], label=f'altitude ({label})')
        if _has(c, 'ref_altitude'):
            ax.plot(c['t'], c['ref_altitude'], '--', lw=0.8, label=f'reference model ({label})')
        if first:
            ax.plot(c['t'], c['setpoint'], 'k:', label='setpoint')
            first = False
    ax.set_ylabel('altitude (m, up)')
    ax.set_title('Altitude (thesis Fig. 4.3/4.4/4.9)')


def _thrust(ax, flights: Flights) -> None:
    for label, c in flights.items():
        ax.plot(c['t'], c['thrust_baseline'], label=f'u_b ({label})')
        if _has(c, 'thrust_adaptive'):
            ax.plot(c['t'], c['thrust_adaptive'], label=f'u_a ({label})')
    ax.set_ylabel('thrust (N, up)')
    ax.set_title('Baseline and adaptive thrust (Fig. 4.5)')


def _speed_disturbance(ax, flights: Flights) -> None:
    ax2 = ax.twinx()
    first = True
    for label, c in flights.items():
        ax.plot(c['t'], c['vertical_speed'], lw=0.9, label=f'vertical speed ({label})')
        if _has(c, 'disturbance_estimate') and np.any(np.asarray(c['disturbance_estimate'])):
            ax2.plot(c['t'], c['disturbance_estimate'], '--',
                     label=f'estimated matched uncertainty ({label})')
        if first and _has(c, 'true_matched_uncertainty'):
            ax2.plot(c['t'], c['true_matched_uncertainty'], 'k:',
                     label='true matched uncertainty W^T f')
        if first and _has(c, 'disturbance'):
            ax2.plot(c['t'], c['disturbance'], color='grey', lw=0.8,
                     label='true external force')
            first = False
    ax.set_ylabel('vertical speed (m/s, up)')
    ax2.set_ylabel('force (N, up)')
    ax2.legend(loc='lower right', fontsize=7)
    ax.set_title('Vertical speed and disturbance estimate (Fig. 4.6/4.10/4.12)')


def _estimation_error(ax, flights: Flights) -> None:
    for label, c in flights.items():
        if _has(c, 'ref_altitude'):
            ax.plot(c['t'], np.asarray(c['altitude']) - np.asarray(c['ref_altitude']),
                    label=f'altitude - reference ({label})')
            ax.plot(c['t'], np.asarray(c['vertical_speed'])
                    - np.asarray(c['ref_vertical_speed']), lw=0.8,
                    label=f'speed - reference ({label})')
    ax.set_ylabel('estimation error (m, m/s)')
    ax.set_title('State estimation errors (Fig. 4.11)')


PANELS = {
    'altitude': _altitude,
    'thrust': _thrust,
    'speed_disturbance': _speed_disturbance,
    'estimation_error': _estimation_error,
}


def overview_figure(flights: Flights, path: Path) -> Path:
    """One PNG with all four panels."""
    fig, axes = plt.subplots(len(PANELS), 1, figsize=(10, 13), sharex=True)
    for ax, draw in zip(axes, PANELS.values()):
        draw(ax, flights)
    return _save_stacked(fig, axes, path)


def _save_stacked(fig, axes, path: Path) -> Path:
    """Grid and legend on every panel, time axis below, saved as a PNG; returns the path."""
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc='upper right', fontsize=7)
    axes[-1].set_xlabel('time (s)')
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def thesis_figures(flights: Flights, out_dir: Path) -> List[Path]:
    """One PNG per panel in out_dir (fig_<panel>.png); returns the paths."""
    out_dir = Path(out_dir)
    paths = []
    for name, draw in PANELS.items():
        fig, ax = plt.subplots(figsize=(10, 4))
        draw(ax, flights)
        ax.grid(True, alpha=0.3)
        ax.legend(loc='upper right', fontsize=7)
        ax.set_xlabel('time (s)')
        fig.tight_layout()
        p = out_dir / f'fig_{name}.png'
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


def replay_figure(flight, labels, results, hovers, path: Path, logged=None) -> Path:
    """
    Draw the replay's figure (ENU): altitude and reference, u_b and u_a, matched uncertainty.

    A fourth panel compares the replayed hover thrust with PX4's estimate (ULogs).
    ``logged`` (own bags) adds what the augmenter logged, dashed.
    """
    logged = logged or {}
    n = 4 if hovers else 3
    fig, axes = plt.subplots(n, 1, figsize=(10, 3.2 * n), sharex=True)
    t = flight.t
    axes[0].plot(t, flight.altitude, 'k', lw=1.0, label='altitude (recorded)')
    for label, r in zip(labels, results):
        axes[0].plot(t, r.ref_altitude, '--', lw=0.9, label=f'reference model ({label})')
    axes[0].set_ylabel('altitude (m, up)')
    axes[1].plot(t, flight.thrust_baseline, 'k', lw=1.0, label='u_b (recorded thrust)')
    for label, r in zip(labels, results):
        axes[1].plot(t, r.thrust_adaptive, lw=0.9, label=f'u_a ({label})')
    if _has(logged, 'thrust_adaptive'):
        axes[1].plot(t, logged['thrust_adaptive'], ':', lw=1.2, label='u_a logged')
    axes[1].set_ylabel('thrust (N, up)')
    for label, r in zip(labels, results):
        axes[2].plot(t, r.matched_uncertainty, lw=0.9, label=f'estimated What^T f ({label})')
    if _has(logged, 'true_matched_uncertainty'):
        axes[2].plot(t, logged['true_matched_uncertainty'], 'k:',
                     label='known matched uncertainty W^T f')
    axes[2].set_ylabel('matched uncertainty (N, up)')
    if hovers:
        ax = axes[3]
        for label, h in zip(labels, hovers):
            ax.plot(t, h['ours'], lw=0.9, label=f'replayed hover thrust ({label})')
        if 'px4' in hovers[0]:
            ax.plot(hovers[0]['px4_t'], hovers[0]['px4'], 'ko-', ms=2, lw=0.8,
                    label="PX4's hover_thrust_estimate (valid)")
        ax.set_ylabel('hover thrust (normalised)')
        ax.set_ylim(0.0, 1.0)
    return _save_stacked(fig, axes, path)
