"""Figures (matplotlib is imported only when a figure is asked for)."""

from __future__ import annotations

import numpy as np

MODE_COLOURS = {-1: "#c0392b", 0: "#7f8c8d", 1: "#2471a3"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _finish(fig, path):
    if path is not None:
        # each figure is laid out by tight_layout already; bbox_inches="tight" drew it once more to
        # measure its extent, about half of a PNG's time
        fig.savefig(path, dpi=110)
        _pyplot().close(fig)
    return fig


def plot_simulation(result, path=None, *, title=None):
    """Force/velocity, force/displacement and force/time with the mode shown."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for mode, colour in MODE_COLOURS.items():
        mask = result.mode == mode
        if not np.any(mask):
            continue
        label = {-1: "flow backward", 0: "locked", 1: "flow forward"}[mode]
        axes[0].plot(result.v[mask], result.force[mask] / 1e3, ".", ms=2, color=colour, label=label)
        axes[1].plot(result.x[mask] * 1e3, result.force[mask] / 1e3, ".", ms=2, color=colour, label=label)
        axes[2].plot(result.t[mask], result.force[mask] / 1e3, ".", ms=2, color=colour, label=label)
    axes[0].set(xlabel="piston velocity (m/s)", ylabel="force (kN)", title="force / velocity")
    axes[1].set(xlabel="displacement (mm)", ylabel="force (kN)", title="force / displacement")
    axes[2].set(xlabel="time (s)", ylabel="force (kN)", title="force / time")
    axes[2].legend(loc="upper right", fontsize=8, markerscale=4)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(title or f"{result.method}: loop area {result.loop_area_J:.4g} J, dt = {result.dt_s:g} s")
    fig.tight_layout()
    return _finish(fig, path)


def plot_comparison(comparison, path=None):
    """Lock vs inverse (vs reference) overlays and their force difference."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    runs = [("lock", comparison.lock, "-"), ("inverse", comparison.inverse, "--")]
    if comparison.reference is not None:
        runs.append(("reference", comparison.reference, ":"))
    for name, result, style in runs:
        axes[0].plot(result.v, result.force / 1e3, style, lw=1, label=name)
        axes[1].plot(result.x * 1e3, result.force / 1e3, style, lw=1, label=name)
    axes[2].plot(comparison.lock.t, comparison.lock.force - comparison.inverse.force, lw=0.8, label="lock - inverse")
    if comparison.reference is not None:
        axes[2].plot(comparison.lock.t, comparison.lock.force - comparison.reference.force, lw=0.8, label="lock - reference")
    axes[0].set(xlabel="piston velocity (m/s)", ylabel="force (kN)", title="force / velocity")
    axes[1].set(xlabel="displacement (mm)", ylabel="force (kN)", title="force / displacement")
    axes[2].set(xlabel="time (s)", ylabel="force difference (N)", title="difference")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"loop area relative difference (lock vs inverse): {comparison.loop_area_rel_diff:.2e}")
    fig.tight_layout()
    return _finish(fig, path)


def plot_damper_functions(damper, path=None, *, fields=(0.0, 1.0, 2.0, 3.0), speed_max=0.4):
    """Seed Fig. 10: (a) force/velocity chi and (b) velocity/force chi^-1 at several fields."""
    from hybridsim.model import valve as physics

    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    speeds = np.linspace(-speed_max, speed_max, 2001)
    styles = ["-", "--", ":", "-."]
    force_max = float(np.max(np.abs(physics.damper_force(speeds, max(fields), damper))))
    forces = np.linspace(-force_max, force_max, 2001)
    for field, style in zip(fields, styles):
        axes[0].plot(speeds, physics.damper_force(speeds, field, damper) / 1e3, style, label=f"{field:g} kV/mm")
        axes[1].plot(forces / 1e3, physics.damper_velocity(forces, field, damper), style, label=f"{field:g} kV/mm")
    axes[0].set(xlabel="velocity (m/s)", ylabel="force (kN)", title="(a) damper function chi: infinite gradient at reversal")
    axes[1].set(xlabel="force (kN)", ylabel="velocity (m/s)", title="(b) inverse chi^-1: zero gradient at yield")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return _finish(fig, path)


def plot_recording_overlay(recording, model_force, path=None, *, mask=None, title=None, label="model"):
    """Measured vs model force against velocity, displacement and time for one recording."""
    plt = _pyplot()
    motion = recording.motion()
    mask = np.ones(recording.t_s.size, dtype=bool) if mask is None else mask
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    axes[0].plot(motion.v_m_s[mask], recording.force_N[mask], ".", ms=1.5, color="0.55", label="measured")
    axes[0].plot(motion.v_m_s[mask], model_force[mask], "-", lw=0.8, color="#c0392b", label=label)
    axes[1].plot(recording.x_m[mask] * 1e3, recording.force_N[mask], ".", ms=1.5, color="0.55", label="measured")
    axes[1].plot(recording.x_m[mask] * 1e3, model_force[mask], "-", lw=0.8, color="#c0392b", label=label)
    axes[2].plot(recording.t_s, recording.force_N, "-", lw=0.8, color="0.55", label="measured")
    axes[2].plot(recording.t_s, model_force, "-", lw=0.8, color="#c0392b", label=label)
    if not np.all(mask):
        axes[2].axvspan(recording.t_s[0], recording.t_s[mask][0], color="#f4d03f", alpha=0.3, label="start-up window")
    axes[0].set(xlabel="velocity (m/s)", ylabel="force (N)", title="force / velocity")
    axes[1].set(xlabel="displacement (mm)", ylabel="force (N)", title="force / displacement")
    axes[2].set(xlabel="time (s)", ylabel="force (N)", title="force / time")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, markerscale=4)
    fig.suptitle(title or recording.name)
    fig.tight_layout()
    return _finish(fig, path)


def plot_residual_map(diagnosis, path=None):
    """Baseline residual rms over cycle phase per recording, and its energy share per regime."""
    plt = _pyplot()
    phase_map = diagnosis.location["phase_map"]
    names = list(phase_map)
    fig, axes = plt.subplots(1, 2, figsize=(14, 0.45 * len(names) + 2.5), gridspec_kw={"width_ratios": [3, 2]})
    image = axes[0].imshow(np.array([phase_map[n] for n in names]), aspect="auto", cmap="magma",
                           extent=[0, 1, len(names) - 0.5, -0.5])
    axes[0].set_yticks(range(len(names)))
    axes[0].set_yticklabels(names, fontsize=8)
    axes[0].set(xlabel="cycle phase", title="baseline residual rms (N) over the motion cycle")
    fig.colorbar(image, ax=axes[0])
    mismatch = diagnosis.location["mismatch"]
    regimes = [m["regime"] for m in mismatch]
    axes[1].barh(regimes, [m["share"] for m in mismatch], color="#c0392b", label="share of residual energy")
    axes[1].barh(regimes, [m["time_share"] for m in mismatch], color="0.6", alpha=0.7, label="share of time")
    axes[1].set(title="where the residual concentrates")
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    return _finish(fig, path)
