"""Locate: where the baseline residual concentrates, and whether it is structured at all.

The baseline residual's energy split by regime (locked, flow, near flow
reversal, near piston reversal, after field steps, high velocity), by recording
and by cycle (drift); structure told from noise against a coloured-noise model of
the residual fitted per recording (:func:`hybridsim.diagnosis.noise.coloured_structure_ratio`);
the white-noise floor estimated from successive differences is reported beside
it (docs/design.md, diagnosis, step 2).
"""

from __future__ import annotations

import math

import numpy as np

from hybridsim.diagnosis.noise import coloured_structure_ratio
from hybridsim.diagnosis.progress import say

#: A residual whose whitened motion-synchronous rms exceeds its chance level under the residual's own
#: AR noise by this factor is called structured (pure coloured noise: 1 +- ~0.03 on a ten-recording set;
#: the generator's nulls' baselines 0.98 to 1.10).
STRUCTURE_RATIO = 1.3
#: Regimes reported when their share of residual energy exceeds their share of time by this factor.
CONCENTRATION = 1.5
#: Bins of the motion cycle in the phase map.
PHASE_BINS = 24
#: Windows reported per regime.
MAX_WINDOWS = 20


def _windows(t, mask, *, gap):
    """Merge the times where ``mask`` holds into [t0, t1] windows (gaps up to ``gap`` bridged)."""
    index = np.flatnonzero(mask)
    if index.size == 0:
        return []
    windows = []
    start = prev = t[index[0]]
    for ti in t[index[1:]]:
        if ti - prev > gap:
            windows.append([float(start), float(prev)])
            start = ti
        prev = ti
    windows.append([float(start), float(prev)])
    return windows


def _near(t, times, width):
    """Samples within ``width`` of any of ``times``."""
    near = np.zeros(t.size, dtype=bool)
    for time in times:
        near |= np.abs(t - time) <= width
    return near


def regimes_of(prepared, damper):
    """Boolean masks per regime for one recording, from the baseline model's own state.

    Returns
    -------
    dict of str -> ndarray of bool (over the recording's samples)
    """
    from hybridsim.simulation.methods import simulate

    recording = prepared.recording
    t = recording.t_s
    result = simulate(damper, prepared.motion, prepared.schedule, duration_s=t[-1] - t[0], t_start_s=t[0],
                      dt_s=prepared.dt_s, sample_times_s=t, x1_initial_m=float(prepared.motion.x_m[0]))
    period = 1.0 / recording.frequency_Hz
    width = max(0.03 * period, 3 * recording.sample_interval_s)
    v = prepared.motion.v_m_s
    masks = {"locked": result.mode == 0, "flow": result.mode != 0}
    masks["near_flow_reversal"] = _near(t, [e.t_s for e in result.events if e.cause == "flow_reversal"], width)
    masks["near_piston_reversal"] = _near(t, t[1:][np.signbit(v[1:]) != np.signbit(v[:-1])], width)
    after = np.zeros(t.size, dtype=bool)
    # real switches only: the stairs of a followed ramp are no field steps
    for ts in prepared.schedule.guarded_switch_times():
        after |= (t >= ts) & (t < ts + max(0.05, 0.1 * period))
    masks["after_field_step"] = after
    masks["high_velocity"] = np.abs(v) > 0.7 * np.max(np.abs(v))
    return masks


def _cycle_profile(prepared, residual):
    """Drift (rms per motion cycle and its trend, or None under three cycles) and the phase map of one recording."""
    t, mask = prepared.recording.t_s, prepared.mask
    period = 1.0 / prepared.recording.frequency_Hz
    cycle = np.floor((t - t[0]) / period).astype(int)
    rms_per_cycle = [float(np.sqrt(np.mean(residual[mask & (cycle == c)] ** 2)))
                     for c in np.unique(cycle[mask]) if np.count_nonzero(mask & (cycle == c)) > 10]
    drift = None
    if len(rms_per_cycle) >= 3:
        slope = np.polyfit(np.arange(len(rms_per_cycle)), rms_per_cycle, 1)[0]
        drift = {"rms_per_cycle_N": rms_per_cycle, "slope_N_per_cycle": float(slope)}
    phase = ((t - t[0]) / period) % 1.0
    bins = np.minimum((phase * PHASE_BINS).astype(int), PHASE_BINS - 1)
    phase_map = [float(np.sqrt(np.mean(residual[mask & (bins == b)] ** 2))) if np.any(mask & (bins == b)) else 0.0
                 for b in range(PHASE_BINS)]
    return drift, phase_map


def _add_regimes(entries, prepared, residual, energy, damper):
    """Accumulate one recording's residual energy, samples, concentration and strong windows per regime."""
    used = residual[prepared.mask]
    for regime, mask in regimes_of(prepared, damper).items():
        mask = mask & prepared.mask
        entry = entries.setdefault(regime, {"energy": 0.0, "samples": 0, "recordings": {}, "windows": []})
        part = float(np.sum(residual[mask] ** 2))
        entry["energy"] += part
        entry["samples"] += int(np.count_nonzero(mask))
        if mask.any() and energy > 0:
            time_share = np.count_nonzero(mask) / np.count_nonzero(prepared.mask)
            entry["recordings"][prepared.name] = (part / energy) / time_share if time_share else 0.0
            strong = mask & (np.abs(residual) > 2.0 * np.sqrt(np.mean(used**2)))
            entry["windows"] += [[prepared.name, *w] for w in _windows(prepared.recording.t_s, strong, gap=0.02)]


def _mismatch(entries, total_energy, total_samples):
    """The regimes whose energy share exceeds their time share by :data:`CONCENTRATION`, most concentrated first."""
    mismatch = []
    for regime, entry in entries.items():
        if entry["samples"] == 0 or total_energy == 0:
            continue
        share = entry["energy"] / total_energy
        time_share = entry["samples"] / total_samples
        concentration = share / time_share
        if concentration >= CONCENTRATION:
            recordings = sorted((name for name, c in entry["recordings"].items() if c >= CONCENTRATION),
                                key=lambda name: -entry["recordings"][name])
            mismatch.append({"regime": regime, "recordings": recordings, "windows_s": entry["windows"][:MAX_WINDOWS],
                             "share": share, "time_share": time_share, "concentration": concentration})
    mismatch.sort(key=lambda m: -m["concentration"])
    return mismatch


def locate(baseline, prepared, *, progress=False):
    """Where the baseline residual concentrates (docs/design.md, diagnosis, step 2).

    Parameters
    ----------
    baseline : FitResult
    prepared : list of PreparedRecording

    Returns
    -------
    dict
        ``mismatch`` (regimes whose energy share exceeds their time share, with
        recordings, windows and share), ``by_recording``, ``drift``,
        ``structure`` (rms against the white-noise floor), ``phase_map``.
    """
    entries, by_recording, drift, phase_map = {}, {}, {}, {}
    total_samples = 0
    for p in prepared:
        residual = np.where(p.mask, p.recording.force_N - baseline.forces[p.name], 0.0)
        energy = float(np.sum(residual**2))
        by_recording[p.name] = {"nrmse": baseline.nrmse[p.name], "energy": energy}
        _add_regimes(entries, p, residual, energy, baseline.damper)
        total_samples += int(np.count_nonzero(p.mask))
        cycle_drift, phase_map[p.name] = _cycle_profile(p, residual)
        if cycle_drift is not None:
            drift[p.name] = cycle_drift
    mismatch = _mismatch(entries, sum(e["energy"] for e in by_recording.values()), total_samples)
    ratio = structure_ratio(baseline, prepared)
    coloured = coloured_structure_ratio(baseline, prepared)
    say(progress, f"residual rms is {ratio:.2f}x the white-noise floor; its motion-synchronous part {coloured:.2f}x "
                  "its chance level under the residual's own coloured (AR) noise; concentrated in "
                  + (", ".join(f"{m['regime']} ({m['share']:.0%} of the energy in {m['time_share']:.0%} of the time)"
                               for m in mismatch) or "no regime"))
    return {"mismatch": mismatch, "by_recording": by_recording, "drift": drift,
            "structure": {"rms_to_white_floor": ratio, "synchronous_to_coloured_floor": coloured,
                          "structured": bool(coloured > STRUCTURE_RATIO)},
            "phase_map": phase_map}


def structure_ratio(fit, prepared):
    """rms of the fit residual over a white-noise floor estimated from successive differences.

    A smooth structured residual barely changes from one sample to the next; white noise adds
    its variance twice to each difference, so ``std(diff(r)) / sqrt(2)`` estimates its level.
    """
    num = den = 0.0
    for p in prepared:
        r = p.residual_N(fit.forces[p.name])
        floor = float(np.std(np.diff(r)) / math.sqrt(2.0))
        num += float(np.sum(r**2))
        den += floor**2 * r.size
    return math.sqrt(num / den) if den > 0 else float("nan")
