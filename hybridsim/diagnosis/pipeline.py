"""Diagnosis: locate the mismatch, name the physics left out, model it, show the fit improve.

docs/design.md, diagnosis.  The diagnosis sees only the recordings and the
nominal config: nothing of the generator.  The recordings are prepared once
here; the baseline and every refit use the same prepared list.

1. **Baseline** -- the seed model recalibrated (:func:`hybridsim.fitting.calibration.fit_recordings`).
2. **Locate** -- where the residual concentrates (:mod:`hybridsim.diagnosis.locate`).
3. **Hypothesise and rank** -- a score test of every catalogue effect
   (:mod:`hybridsim.diagnosis.rank`).
4. **Test and select** -- refits, the acceptance rule judged by cross-validation
   (:mod:`hybridsim.diagnosis.crossval`), a backward step (:mod:`hybridsim.diagnosis.select`).
   Greedy: the search repeats once for a second effect.  Then, where a structured residual
   remains, the open vocabulary: a discovered term (:mod:`hybridsim.diagnosis.discovery`),
   judged by the same rule.
   Optionally the peers (Bouc-Wen, Spencer) are fitted beside, with the same split (:mod:`hybridsim.peers`).
5. **Report** -- ``diagnosis.json``, ``report.md`` and figures (:mod:`hybridsim.diagnosis.report`).
"""

from __future__ import annotations

import time
from dataclasses import replace

from hybridsim.diagnosis.discovery import run_discovery
from hybridsim.diagnosis.locate import STRUCTURE_RATIO, locate
from hybridsim.diagnosis.noise import coloured_structure_ratio
from hybridsim.diagnosis.progress import advance, holdout_text, say
from hybridsim.diagnosis.rank import rank
from hybridsim.diagnosis.report import Diagnosis, write_report
from hybridsim.diagnosis.select import SHORTLIST, Refit, Selection
from hybridsim.effects import EffectContext
from hybridsim.fitting.calibration import fit_recordings
from hybridsim.fitting.preparation import prepare_all
from hybridsim.errors import InputError, NumericalError
from hybridsim.peers import PEERS, fit_peer
from hybridsim.progress import Progress


def verdict_of(missing, final_ratio, location):
    """The one-sentence answer: what was found, and whether a structured residual remains.

    ``final_ratio`` and the location's ``structured`` are judged against a coloured-noise model of
    the residual (:func:`hybridsim.diagnosis.noise.coloured_structure_ratio`), so the sensor's own
    coloured noise is not called structure.
    """
    if missing:
        verdict = "missing physics found: " + ", ".join(missing)
        if final_ratio > STRUCTURE_RATIO:
            verdict += (f"; a structured residual remains ({final_ratio:.2f}x the coloured-noise floor) "
                        "that no candidate explains")
        return verdict
    if location["structure"]["structured"]:
        where = ", ".join(m["regime"] for m in location["mismatch"][:3]) or "no single regime"
        return (f"a structured residual remains at {where} "
                f"({location['structure']['synchronous_to_coloured_floor']:.2f}x the coloured-noise floor) "
                "that no candidate explains")
    return "no missing physics found"


def structured_residual_remains(fit, prepared):
    """Whether ``fit`` leaves a structured residual: its motion-synchronous part above
    :data:`STRUCTURE_RATIO` times its chance level under the residual's own coloured noise
    (:func:`hybridsim.diagnosis.noise.coloured_structure_ratio`), the same measure the verdict uses.

    Neither the rms against a white floor nor :func:`locate`'s regime concentration is used: on
    coloured noise alone the first reaches 3.7 to 6.9 and the second names a regime in 8 of 10
    truth-generator nulls, while the coloured measure (its noise model fitted off the motion
    harmonics) stays at 0.98 to 1.10 on the baselines of 20 nulls and reaches 3.8 to 14 on the
    out-of-catalogue sets that discovery reads, 1.44 on the measured MR set (docs/notes.md,
    2026-12-20).  Discovery's own cross-validation over recordings then judges any term.
    """
    return coloured_structure_ratio(fit, prepared) > STRUCTURE_RATIO


def check_peer_names(peers):
    """``peers`` as a tuple of known, distinct peer names (a single name may be given as a string).

    Raises
    ------
    InputError
        For an unknown name, before any work is done.
    """
    names = (peers,) if isinstance(peers, str) else tuple(peers)
    for name in names:
        if name not in PEERS:
            raise InputError(f"unknown peer model {name!r} (known: {', '.join(PEERS)})", key="peers")
    return tuple(dict.fromkeys(names))


def _steps(shortlist, rounds, peers):
    """Fits and passes a diagnosis makes at most (the bar's total).

    The baseline, locate, each round's ranking and refits, the backward step's refits (one per
    accepted effect, at most ``rounds``, when two or more were accepted) and the peers.
    """
    return 2 + rounds * (1 + shortlist) + (rounds if rounds >= 2 else 0) + len(peers)


def diagnose(recordings, config, *, progress=False, quiet=False, shortlist=SHORTLIST, rounds=2, peers=(),
             discovery=True, before_effects=None):
    """Run the whole diagnosis on a recording set (see the module docstring).

    Parameters
    ----------
    recordings : list of Recording or PreparedRecording
    config : RigConfig
        The nominal config.
    progress : bool
        Report progress on stderr: a bar in a terminal, the ``diagnose:`` lines otherwise.
    quiet : bool
        With ``progress``, no bar even in a terminal (the lines instead).
    shortlist : int
        Candidates refitted per round.
    rounds : int
        Most effects added (0: the baseline and where it differs only, no search).
    peers : sequence of str
        Phenomenological models to fit beside, with the same split
        (:data:`hybridsim.peers.PEERS`: ``"bouc_wen"``, ``"spencer"``); none by default.
    discovery : bool or "always"
        Look for a discovered term where a structured residual remains after the catalogue
        (:func:`structured_residual_remains`); ``"always"``: whatever the residual (discovery's
        cross-validation over recordings is then the only test of structure).
    before_effects : callable, optional
        Called (with no argument) once the seed model is calibrated, before the first run with an
        effect on: the command line waits there for the hooks' loop a second process compiles
        (:mod:`hybridsim.app.warm`).

    Returns
    -------
    Diagnosis
    """
    started = time.perf_counter()
    peers = check_peer_names(peers)
    for name, value, least in (("rounds", rounds, 0), ("shortlist", shortlist, 1)):
        if not isinstance(value, int) or isinstance(value, bool) or value < least:
            raise InputError(f"must be a whole number of at least {least}, got {value!r}", key=name)
    if progress:
        with Progress(_steps(shortlist, rounds, peers), description="diagnose", unit="steps", quiet=quiet,
                      count_lines=False) as bar:
            result = _diagnose(recordings, config, bar, shortlist, rounds, peers, discovery, before_effects)
            bar.finish()  # a search that stopped early skipped the rest
    else:
        result = _diagnose(recordings, config, False, shortlist, rounds, peers, discovery, before_effects)
    return replace(result, elapsed_s=time.perf_counter() - started)


def _diagnose(recordings, config, progress, shortlist, rounds, peers, discovery, before_effects=None):
    """:func:`diagnose`'s work; ``progress`` is false or a :class:`~hybridsim.progress.Progress`."""
    context = EffectContext.of(config)
    prepared = prepare_all(recordings)
    say(progress, f"baseline: calibrating the seed model on {len(prepared)} recordings")
    baseline = fit_recordings(prepared, config)
    advance(progress)
    say(progress, f"baseline NRMSE fit {baseline.nrmse_fit:.4f}, {holdout_text(baseline.nrmse_holdout)}")
    if before_effects is not None:
        before_effects()
    location = locate(baseline, prepared, progress=progress)
    advance(progress)
    selection = Selection(Refit(prepared, config, baseline.holdout), baseline, progress=progress)
    rankings = []
    for round_number in range(1, rounds + 1):
        # every effect not accepted is ranked again: the model it was judged against has changed (a large
        # effect can mask a smaller one in round 1: a thermal drift over entrained air's stiffening)
        ranking = rank(selection.current, prepared, context=context, active=selection.accepted, progress=progress)
        rankings.append(ranking)
        advance(progress)
        if not selection.forward(ranking, round_number, shortlist=shortlist):
            break
    if len(selection.accepted) >= 2:
        selection.backward()
    discovered, discovery_summary = [], {"ran": False}
    if discovery not in (True, False, "always"):
        raise InputError(f"discovery must be True, False or 'always', got {discovery!r}", key="discovery")
    if discovery == "always" or (discovery and structured_residual_remains(selection.current, prepared)):
        discovered, discovery_summary = run_discovery(selection, context=context, round_number=len(rankings) + 1,
                                                      progress=progress)
    missing = list(selection.accepted)
    final_location = locate(selection.current, prepared) if missing or discovered else location
    final_ratio = final_location["structure"]["synchronous_to_coloured_floor"]
    verdict = verdict_of(missing, final_ratio, location)
    say(progress, verdict)
    fitted_peers, peer_errors = {}, {}
    for name in peers:
        say(progress, f"peer {name}: fitting with the same hold-out split")
        try:
            fitted_peers[name] = fit_peer(prepared, name, holdout=baseline.holdout)
            advance(progress)
        except NumericalError as error:
            # a peer that cannot be integrated on these recordings is reported, not a lost diagnosis
            peer_errors[name] = str(error)
            say(progress, f"peer {name}: {error}")
            continue
        say(progress, f"peer {name}: NRMSE fit {fitted_peers[name].nrmse_fit:.4f}, "
                      f"{holdout_text(fitted_peers[name].nrmse_holdout)}")
    return Diagnosis(baseline=baseline, final=selection.current, location=location, rankings=rankings,
                     candidates=selection.candidates, missing_physics=missing, verdict=verdict, prepared=prepared,
                     elapsed_s=0.0, peers=fitted_peers, peer_errors=peer_errors,
                     discovered=discovered, discovery=discovery_summary,
                     cross_validation={"baseline": selection.baseline_cv, "final": selection.current_cv.summary(),
                                       "folds": selection.folds, "final_synchronous_to_coloured_floor": final_ratio},
                     final_location=final_location, search={"rounds": rounds, "shortlist": shortlist})


__all__ = ["Diagnosis", "diagnose", "structured_residual_remains", "verdict_of", "write_report"]
