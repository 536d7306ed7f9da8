"""Command line (docs/design.md section 9; the names are a contract).

Exit status: 0 done; 2 bad input (:class:`~hybridsim.errors.InputError`: one
message on stderr naming the file, line, column or key, no traceback); 1 an
internal failure -- a :class:`~hybridsim.errors.NumericalError` or another
error of our own arithmetic, reported in one line naming the step the command
was at (and the recording, where the error knows it), no traceback unless
``HYBRIDSIM_DEBUG=1``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from hybridsim.errors import InputError, NumericalError


class Stage:
    """What a command is doing now, so a failure message can say where it happened."""

    def __init__(self, command):
        self.command = command
        self.now = "start"

    def __call__(self, description):
        self.now = description

    def __str__(self):
        return f"{self.command}, {self.now}"


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit status 2."""

    def error(self, message):
        raise InputError(f"{self.prog}: {message}")


#: API keyword -> command-line option, so messages name what the user typed
_OPTION_NAMES = {"dt": "--dt", "duration_s": "--duration-s", "sample_hz": "--sample-hz",
                 "field": "--field-kv-mm/--field-schedule", "amplitude": "--amplitude-mm",
                 "frequency": "--frequency-hz", "method": "--method"}


def _add_simulation_options(parser):
    parser.add_argument("--config", help="rig config TOML (default: the nominal rig preset)")
    parser.add_argument("--amplitude-mm", type=float, default=8.0, help="sinusoid amplitude, mm (default 8)")
    parser.add_argument("--frequency-hz", type=float, default=2.0, help="sinusoid frequency, Hz (default 2)")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--field-kv-mm", type=float, default=None,
                       help="constant control input (kV/mm; the config's unit for a lumped MR damper), default 2")
    group.add_argument("--field-schedule", default=None, help='"time_s:kV_per_mm,..." pairs, e.g. "0:4,1.0:0,1.25:4"')
    parser.add_argument("--duration-s", type=float, default=1.0, help="simulated time, s (default 1)")
    parser.add_argument("--dt", type=float, default=1e-5, help="fixed step, s (default 1e-5)")
    parser.add_argument("--sample-hz", type=float, default=1000.0, help="output sample rate, Hz (default 1000)")
    parser.add_argument("--json", dest="json_path", help="write the summary JSON here")
    parser.add_argument("--plot", dest="plot_path", help="write the figure (PNG) here")


def _add_config_and_out(parser, out_help, *, config="nominal config"):
    """``--config`` (optional, the nominal rig preset by default) and the required ``--out``."""
    parser.add_argument("--config", help=f"{config} (default: the nominal rig preset)")
    parser.add_argument("--out", required=True, help=out_help)


def _add_quiet_option(parser):
    parser.add_argument("--quiet", action="store_true", help="no progress bar (the plain progress lines stay)")


def _inputs(args):
    from hybridsim.fitting.recordings import DEFAULT_STROKE_M
    from hybridsim.model.config import load_config
    from hybridsim.model.inputs import FieldSchedule, SineMotion

    config = load_config(args.config)
    motion = SineMotion(args.amplitude_mm * 1e-3, args.frequency_hz)
    if args.field_schedule is not None:
        field = FieldSchedule.parse(args.field_schedule)
    else:
        field = FieldSchedule.constant(2.0 if args.field_kv_mm is None else args.field_kv_mm)
    for name in ("duration_s", "dt", "sample_hz", "amplitude_mm", "frequency_hz"):
        value = getattr(args, name)
        if not math.isfinite(value):
            raise InputError(f"must be finite, got {value}", key="--" + name.replace("_", "-"))
    if abs(args.amplitude_mm) * 1e-3 > DEFAULT_STROKE_M:
        # the stroke a recording is held to: beyond it the run is a unit slip, not a damper test
        raise InputError(f"{args.amplitude_mm:g} mm is beyond the stroke (|x| <= {DEFAULT_STROKE_M * 1e3:g} mm) "
                         "that recordings are held to: wrong unit?", key="--amplitude-mm")
    return config, motion, field


def _write_json(path, data, *, allow_nan=True):
    Path(path).write_text(json.dumps(data, indent=2, default=float, allow_nan=allow_nan) + "\n", encoding="utf-8")


def _non_finite_entries(value, where=""):
    """Dotted paths of every NaN or infinity inside a JSON-like value."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return []
    if isinstance(value, dict):
        return [p for key, item in value.items() for p in _non_finite_entries(item, f"{where}.{key}" if where else str(key))]
    if isinstance(value, (list, tuple)):
        return [p for i, item in enumerate(value) for p in _non_finite_entries(item, f"{where}[{i}]")]
    try:
        number = float(value)
    except (TypeError, ValueError):
        return []
    return [] if math.isfinite(number) else [where or "value"]


def _fit_json(result, directory):
    """``fit.json``'s mapping, or NumericalError if any number in it is not finite.

    The one legitimate gap, a hold-out NRMSE when nothing is held out, is written
    as ``null``; everything else must be a finite number (a NaN in ``fit.json``
    is a failed fit, never a result).
    """
    data = result.to_json()
    if not result.holdout:
        data["nrmse_holdout"] = None
    bad = _non_finite_entries(data)
    if bad:
        shown = ", ".join(bad[:5]) + (f" and {len(bad) - 5} more" if len(bad) > 5 else "")
        raise NumericalError(f"the fit of {directory} ended with non-finite values ({shown}); nothing was written")
    return data


def _print_recording_warnings(recordings):
    for recording in recordings:
        for warning in recording.warnings:
            print(f"warning: {warning}", file=sys.stderr)


def _command_simulate(args):
    from hybridsim.simulation.methods import simulate

    config, motion, field = _inputs(args)
    args.stage(f"simulation ({args.method})")
    result = simulate(config, motion, field, method=args.method, duration_s=args.duration_s, dt_s=args.dt,
                      sample_hz=args.sample_hz)
    if args.csv_path:
        result.write_csv(args.csv_path)
    if args.json_path:
        _write_json(args.json_path, result.summary())
    if args.plot_path:
        result.plot(args.plot_path)
    window = result.loop_window_s
    print(f"{result.method}: loop area {result.loop_area_J:.6g} J ({window[0]:g}-{window[1]:g} s), peak force {result.peak_force_N:.6g} N, "
          f"{len(result.events)} mode changes, {result.steps} steps in {result.elapsed_s:.3g} s")
    for warning in result.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    return 0


def _command_compare(args):
    from hybridsim.simulation.methods import compare

    config, motion, field = _inputs(args)
    args.stage("simulation (lock, inverse, reference)")
    both = compare(config, motion, field, duration_s=args.duration_s, dt_s=args.dt, sample_hz=args.sample_hz)
    summary = both.summary()
    if args.json_path:
        _write_json(args.json_path, summary)
    if args.plot_path:
        both.plot(args.plot_path)
    print(f"loop area: lock {both.lock.loop_area_J:.9g} J, inverse {both.inverse.loop_area_J:.9g} J, "
          f"reference {both.reference.loop_area_J:.9g} J")
    print(f"lock vs inverse: loop area relative difference {summary['loop_area_rel_diff']:.3e}, "
          f"force max |diff| {summary['force_max_abs_diff_N']:.3e} N, rms {summary['force_rms_diff_N']:.3e} N")
    return 0


def _load_ranges(path):
    """RANGES.toml: ``[ranges]`` dotted config keys -> list or {start, stop, num}; optional ``[job]``."""
    import tomllib

    import numpy as np

    try:
        text = Path(path).read_text(encoding="utf-8-sig")  # a byte-order mark is not part of the TOML
        data = tomllib.loads(text)
    except FileNotFoundError:
        raise InputError("ranges file not found", file=path) from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise InputError(f"cannot read ranges: {error}", file=path) from None
    unknown = set(data) - {"ranges", "job"}
    if unknown:
        raise InputError(f"unknown section [{sorted(unknown)[0]}] (known: [ranges], [job])", file=path)
    ranges = {}
    for key, spec in data.get("ranges", {}).items():
        if isinstance(spec, list) and spec and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in spec):
            ranges[key] = [float(v) for v in spec]
        elif isinstance(spec, dict) and set(spec) == {"start", "stop", "num"}:
            try:
                ranges[key] = list(np.linspace(float(spec["start"]), float(spec["stop"]), int(spec["num"])))
            except (TypeError, ValueError):
                raise InputError("start, stop must be numbers and num an integer", file=path, key=f"ranges.{key}") from None
        else:
            raise InputError("must be a list of numbers or {start, stop, num}", file=path, key=f"ranges.{key}")
    if not ranges:
        raise InputError("no [ranges] given", file=path, key="ranges")
    job = data.get("job", {})
    allowed = {"amplitude_mm": 8.0, "frequency_hz": 2.0, "field_kv_mm": 2.0, "field_schedule": None,
               "duration_s": 1.0, "dt": 1e-5, "sample_hz": 1000.0}
    for key in job:
        if key not in allowed:
            raise InputError(f"unknown key (known: {', '.join(allowed)})", file=path, key=f"job.{key}")
    settings = {**allowed, **job}
    return ranges, settings


class _ReportingExecutor:
    """An executor for :func:`hybridsim.simulation.batch.sweep` that reports each finished chunk.

    ``sweep`` submits every chunk as ``submit(fn, dampers, ...)``; with no inner
    executor the chunk runs at once in this thread (the numba batch is parallel
    over cores itself), else on ``inner`` (a ``dask.distributed`` executor, say).
    """

    def __init__(self, progress, inner=None):
        self.progress = progress
        self.inner = inner

    def submit(self, function, chunk, *arguments, **keywords):
        from concurrent.futures import Future

        if self.inner is not None:
            future = self.inner.submit(function, chunk, *arguments, **keywords)
            future.add_done_callback(lambda done: self.progress.update(len(chunk)))
            return future
        future = Future()
        try:
            future.set_result(function(chunk, *arguments, **keywords))
        except BaseException as error:  # noqa: BLE001 -- handed to sweep through the future, as an executor would
            future.set_exception(error)
        self.progress.update(len(chunk))
        return future


def _command_sweep(args):
    import numpy as np

    from hybridsim.model.config import load_config
    from hybridsim.model.inputs import FieldSchedule, SineMotion
    from hybridsim.progress import Progress
    from hybridsim.simulation.batch import parameter_grid, sweep

    ranges, job = _load_ranges(args.ranges)
    config = load_config(args.config)
    sets = parameter_grid(ranges)
    motion = SineMotion(float(job["amplitude_mm"]) * 1e-3, float(job["frequency_hz"]))
    field = (FieldSchedule.parse(job["field_schedule"]) if job["field_schedule"] is not None
             else FieldSchedule.constant(float(job["field_kv_mm"])))
    options = dict(duration_s=float(job["duration_s"]), dt_s=float(job["dt"]), sample_hz=float(job["sample_hz"]))
    client = None
    inner = None
    if args.scheduler:
        try:
            from dask.distributed import Client
        except ImportError:
            raise InputError("--scheduler needs dask.distributed: pip install 'hybridsim[distributed]'", key="--scheduler") from None
        client = Client(args.scheduler)
        inner = client.get_executor()
    args.stage(f"sweep of {len(sets)} sets")
    try:
        with Progress(len(sets), description="sweep", unit="sets", quiet=args.quiet) as progress:
            result = sweep(config, motion, field, sets, executor=_ReportingExecutor(progress, inner), **options)
    finally:
        if client is not None:
            client.close()
    keys = list(ranges)
    columns = {key: np.array([s[key] for s in sets]) for key in keys}
    columns.update(loop_area_J=result.loop_area_J, dissipated_J=result.dissipated_J,
                   peak_force_N=result.peak_force_N, status=result.status)
    out = Path(args.out)
    if out.suffix == ".parquet":
        try:
            import pyarrow
            import pyarrow.parquet
        except ImportError:
            raise InputError("writing Parquet needs pyarrow (or give a .csv path)", key="--out") from None
        pyarrow.parquet.write_table(pyarrow.table(columns), out)
    else:
        with open(out, "w", encoding="utf-8") as handle:
            handle.write(",".join(columns) + "\n")
            for i in range(len(sets)):
                handle.write(",".join(repr(float(columns[c][i])) if c != "status" else str(int(columns[c][i])) for c in columns) + "\n")
    failed = int(np.count_nonzero(result.status))
    print(f"sweep: {len(sets)} sets in {result.elapsed_s:.3g} s of kernel time -> {out}" + (f" ({failed} failed)" if failed else ""))
    return 0


def _read_set_and_output(args):
    """The nominal config, the recording set (its warnings printed) and the output folder (created)."""
    from hybridsim.fitting.recordings import read_recording_set
    from hybridsim.model.config import load_config

    args.stage("reading the config and the recordings")
    config = load_config(args.config)
    recordings = read_recording_set(args.directory, config=config)
    _print_recording_warnings(recordings)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    return config, recordings, out


def _command_fit(args):
    from hybridsim.fitting.calibration import fit_recordings, prepare_recording
    from hybridsim.plots import plot_recording_overlay

    config, recordings, out = _read_set_and_output(args)
    print(f"fit: {len(recordings)} recordings from {args.directory}, {config.form} config {config.source}", file=sys.stderr)
    args.stage(f"calibration of {args.directory}")
    result = fit_recordings(recordings, config, progress=True, quiet=args.quiet)
    data = _fit_json(result, args.directory)
    args.stage(f"writing {out}")
    _write_json(out / "fit.json", data, allow_nan=False)
    result.config.save(out / "fitted.toml")
    figures = out / "figures"
    figures.mkdir(exist_ok=True)
    for recording in recordings:
        args.stage(f"figure of {recording.name}")
        mask = prepare_recording(recording).mask
        role = "hold-out" if recording.name in result.holdout else "fit"
        plot_recording_overlay(recording, result.forces[recording.name], figures / f"{Path(recording.name).stem}.png",
                               mask=mask, title=f"{recording.name} ({role}): NRMSE {result.nrmse[recording.name]:.3f}",
                               label="calibrated seed model")
    for key, value in result.params.items():
        error = result.stderr.get(key)
        print(f"  {key} = {value:.6g}" + (f" +/- {error:.2g}" if error is not None else " (fixed)"))
    held_out = (f"hold-out {result.nrmse_holdout:.4f} ({', '.join(result.holdout)})" if result.holdout
                else "no recording held out")
    print(f"NRMSE: fit {result.nrmse_fit:.4f}, {held_out}")
    print(f"wrote {out / 'fit.json'}, {out / 'fitted.toml'} and {len(recordings)} figures in {figures}")
    return 0


def _command_synth(args):
    import json

    from hybridsim import effects
    from hybridsim.fitting.calibration import fit_recordings
    from hybridsim.model.config import load_config
    from hybridsim.fitting.recordings import read_recording_set
    from hybridsim.synthetic.generator import write_set
    from hybridsim.synthetic.proof import effects_of
    from hybridsim.synthetic.truth import write_truth_set

    out = Path(args.out)
    if args.generator == "white_noise":
        from hybridsim.synthetic.white_noise import WhiteNoisePlan, write_white_noise_set

        if args.effect not in ("field_lag", "none"):
            raise InputError(f"the white_noise generator conceals field_lag or none, got {args.effect!r}", key="--effect")
        plan = WhiteNoisePlan() if args.effect == "field_lag" else WhiteNoisePlan(lag_time_constant_s=0.0)
        args.stage(f"generation of the white-noise {args.effect} set (seed {args.seed})")
        truth, truth_path = write_white_noise_set(args.seed, out, truth_path=args.truth, plan=plan)
    elif args.generator == "truth":
        kinds = effects_of(args.effect)  # truth kinds, or the catalogue names of their forms
        args.stage(f"generation of the {args.effect} set (seed {args.seed}, truth generator)")
        truth, truth_path = write_truth_set(args.seed, out, truth_path=args.truth, effects=kinds or "none")
    else:
        if args.effect != "none" and args.effect not in effects.catalogue_names():
            raise InputError(f"unknown effect {args.effect!r} (known: none, {', '.join(effects.catalogue_names())})", key="--effect")
        args.stage(f"generation of the {args.effect} set (seed {args.seed})")
        truth, truth_path = write_set(args.effect, args.seed, out, truth_path=args.truth)
    print(f"synth: {len(truth['recordings'])} recordings with {args.effect} concealed (seed {args.seed}) in {out}; truth in {truth_path}")
    if not args.no_check:
        # how plausible does the recalibrated seed model look?  (the report the issue asks for)
        args.stage(f"calibration of {out}")
        config = load_config(out / "config.toml")
        fit = fit_recordings(read_recording_set(out, config=config), config)
        # the noise floor pooled like the fit's NRMSE: sqrt(sum noise^2 / sum F^2) over the fit recordings
        energies = truth["noise_energy_by_recording"]
        fitted = [name for name in energies if name not in fit.holdout]
        floor = (sum(energies[n]["noise_energy_offset_removed_N2"] for n in fitted) / sum(energies[n]["force_energy_N2"] for n in fitted)) ** 0.5
        ratio = fit.nrmse_fit / floor
        print(f"  recalibrated seed model: NRMSE fit {fit.nrmse_fit:.4f}, hold-out {fit.nrmse_holdout:.4f}; "
              f"noise floor {floor:.4f} ({ratio:.2f}x)")
        truth["baseline_check"] = {"nrmse_fit": fit.nrmse_fit, "nrmse_holdout": fit.nrmse_holdout,
                                   "noise_floor_fit_recordings": floor, "ratio_to_noise_floor": ratio}
        truth_path.write_text(json.dumps(truth, indent=2) + "\n", encoding="utf-8")
    return 0


def _command_diagnose(args):
    from hybridsim.app import warm
    from hybridsim.diagnosis.pipeline import diagnose, write_report

    peers = _peer_names(args.peers)  # refused before any work is done
    if args.rounds < 1:
        raise InputError(f"must be at least 1 (the most effects the search adds), got {args.rounds}", key="--rounds")

    config, recordings, out = _read_set_and_output(args)
    args.stage(f"diagnosis of {args.directory}")
    # on an empty cache a second core compiles the hooks' loop while the calibration runs the seed model's
    with warm.head_start() as head_start:
        result = diagnose(recordings, config, progress=True, quiet=args.quiet, peers=peers, rounds=args.rounds,
                          before_effects=None if head_start is None else head_start.wait_for_hooks)
    args.stage(f"writing the report to {out}")
    json_path, report_path = write_report(result, out)
    print(result.verdict)
    print(f"NRMSE fit {result.baseline.nrmse_fit:.4f} -> {result.final.nrmse_fit:.4f}, "
          + (f"hold-out {result.baseline.nrmse_holdout:.4f} -> {result.final.nrmse_holdout:.4f}" if result.baseline.holdout
             else "no recording held out") + f" ({result.elapsed_s:.0f} s)")
    print(f"wrote {json_path}, {report_path} and figures in {out / 'figures'}")
    return 0


def _peer_names(text):
    """``--peers``: comma-separated peer model names (each once), or ``none``."""
    from hybridsim.peers import PEERS

    names = [] if text.strip() == "none" else [name.strip() for name in text.split(",") if name.strip()]
    for name in names:
        if name not in PEERS:
            raise InputError(f"unknown peer model {name!r} (known: {', '.join(PEERS)}, or none)", key="--peers")
    return list(dict.fromkeys(names))


def _command_prove(args):
    from hybridsim.synthetic.proof import run_proof

    args.stage(f"proof over {args.seeds} seed(s), {args.generator} generator")
    selection = None if args.kinds is None else [entry for entry in args.kinds.split(",") if entry.strip()]
    return run_proof(seeds=args.seeds, out=args.out, generator=args.generator, selection=selection, resume=args.resume,
                     quiet=args.quiet)


def _command_demo(args):
    from hybridsim.app.demo import run_demo

    args.stage("demo")
    return run_demo(out=args.out)


def build_parser():
    parser = _Parser(prog="hybridsim", description="ER/MR damper model of Sims et al.: simulate, compare, demo")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    simulate = sub.add_parser("simulate", help="simulate the damper under a sinusoidal motion")
    _add_simulation_options(simulate)
    simulate.add_argument("--method", choices=("lock", "inverse", "reference"), default="lock")
    simulate.add_argument("--csv", dest="csv_path", help="write t_s,x_m,F_N,E_kV_per_mm,x1_m,mode here")
    simulate.set_defaults(handler=_command_simulate)
    comp = sub.add_parser("compare", help="run technique 1, technique 2 and the SciPy reference on the same inputs")
    _add_simulation_options(comp)
    comp.set_defaults(handler=_command_compare)
    sw = sub.add_parser("sweep", help="run a grid of parameter sets (technique 1, parallel), one table row per set")
    sw.add_argument("ranges", help="RANGES.toml: [ranges] dotted config keys -> list or {start, stop, num}; optional [job]")
    _add_config_and_out(sw, "output table (.csv, or .parquet with pyarrow)", config="base rig config")
    sw.add_argument("--scheduler", help="dask.distributed scheduler address: run the chunks on its workers")
    _add_quiet_option(sw)
    sw.set_defaults(handler=_command_sweep)
    fit = sub.add_parser("fit", help="calibrate the seed model to a recording set (seed section 7)")
    fit.add_argument("directory", help="folder of recordings (.csv or .mat)")
    _add_config_and_out(fit, "output folder: fit.json, fitted.toml, figures/")
    _add_quiet_option(fit)
    fit.set_defaults(handler=_command_fit)
    synth = sub.add_parser("synth", help="write a synthetic recording set with one effect (or none) concealed")
    synth.add_argument("--effect", required=True,
                       help="'none', a catalogue name, or (truth generator) a truth kind or two joined by '+'")
    synth.add_argument("--generator", choices=("truth", "catalogue", "white_noise"), default="truth",
                       help="truth: the independent generator with drawn rates, plans and effect forms (default); "
                            "catalogue: the catalogue's own effect laws on the fixed 11-test plan; "
                            "white_noise: four 6 s white-noise tests of an MR damper at 3 kHz with a noisy "
                            "on/off command in volts (--effect field_lag or none)")
    synth.add_argument("--seed", type=int, default=0, help="seed of the generator (same seed, same bytes)")
    synth.add_argument("--out", required=True, help="folder for the recordings and the nominal config.toml")
    synth.add_argument("--truth", help="where the truth goes (default DIR.truth.json, beside DIR)")
    synth.add_argument("--no-check", action="store_true", help="skip the recalibration that reports plausibility")
    synth.set_defaults(handler=_command_synth)
    diag = sub.add_parser("diagnose", help="locate the mismatch, name the missing physics, model it, show the fit improve")
    diag.add_argument("directory", help="folder of recordings (.csv or .mat)")
    _add_config_and_out(diag, "output folder: diagnosis.json, report.md, figures/")
    diag.add_argument("--peers", default="bouc_wen,spencer",
                      help="phenomenological models fitted beside with the same split: comma-separated names from "
                           "bouc_wen, spencer, or 'none' (default: both)")
    diag.add_argument("--rounds", type=int, default=2,
                      help="selection rounds, the most catalogue effects the search adds (default 2); each round "
                           "refits its shortlist, so more rounds take longer")
    _add_quiet_option(diag)
    diag.set_defaults(handler=_command_diagnose)
    prove = sub.add_parser("prove", help="diagnose synthetic sets with each effect (and none) concealed: the confusion table")
    prove.add_argument("--seeds", type=int, default=1, help="sets per effect (default 1)")
    prove.add_argument("--out", default="hybridsim-prove", help="output folder (default ./hybridsim-prove)")
    prove.add_argument("--generator", choices=("truth", "catalogue"), default="truth",
                       help="truth: independent generator, singles, pairs and nulls (default); catalogue: each catalogue effect")
    prove.add_argument("--kinds", default=None,
                       help="comma-separated sets to run (truth generator): nulls, singles, pairs, outside, all, none, "
                            "none/white, none/coloured, a kind or catalogue name, or 'a+b' (default nulls,singles,pairs)")
    prove.add_argument("--resume", action="store_true", help="keep the finished runs of OUT/prove.json and run the rest")
    _add_quiet_option(prove)
    prove.set_defaults(handler=_command_prove)
    demo = sub.add_parser("demo", help="the whole story on built-in data")
    demo.add_argument("--out", default="hybridsim-demo", help="output folder (default ./hybridsim-demo)")
    demo.set_defaults(handler=_command_demo)
    return parser


def _numerical_failure_types():
    import numpy as np

    # ours (NumericalError is a RuntimeError), and what float arithmetic and linear algebra raise
    return (RuntimeError, ArithmeticError, np.linalg.LinAlgError)


def _one_line(text):
    return " ".join(str(text).split())


#: Output options that name a file (the rest of ``--out`` name a folder)
_OUTPUT_FILES = {"csv_path": "--csv", "json_path": "--json", "plot_path": "--plot"}


def _nearest_existing(path):
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _check_output_paths(args):
    """Refuse, before any work, an output path that cannot be written (bad input: exit 2, the option named).

    A file's folder must exist (as the shell's own redirections ask), and the file be writable
    where it exists (``/dev/stdout`` is); an output folder is created by its command, so only
    its nearest existing part must be a writable folder, and the folder itself not a file.
    """
    files = dict(_OUTPUT_FILES, out="--out") if args.command == "sweep" else dict(_OUTPUT_FILES)
    checks = [(getattr(args, attribute, None), option, _output_file_problem) for attribute, option in files.items()]
    if args.command != "sweep":
        checks.append((getattr(args, "out", None), "--out", _output_folder_problem))
    for value, option, problem_of in checks:
        if not value:
            continue
        try:
            problem = problem_of(value)
        except OSError as error:  # a folder on the way that cannot be searched
            problem = f"cannot be reached: {error.strerror or error}"
        if problem:
            raise InputError(problem, key=option)


def _output_file_problem(value):
    path = Path(value)
    if path.is_dir():
        return f"{value} is a folder; give a file name"
    if path.exists():
        return None if os.access(path, os.W_OK) else f"{value} is not writable"
    if not path.parent.is_dir():
        return f"the folder {path.parent} does not exist"
    return None if os.access(path.parent, os.W_OK) else f"the folder {path.parent} is not writable"


def _output_folder_problem(value):
    path = Path(value)
    if path.exists() and not path.is_dir():
        return f"{value} is a file; give a folder for the outputs"
    existing = _nearest_existing(path)
    if not existing.is_dir():
        return f"{existing} is a file, so the folder {value} cannot be made"
    return None if os.access(existing, os.W_OK) else f"the folder {existing} is not writable"


def main(argv=None):
    """Entry point of the ``hybridsim`` console script; returns the exit status.

    0 done; 2 bad input (:class:`InputError`); 1 an internal failure: one line on
    stderr naming the command's step (and the recording, where the error names
    one), no traceback unless ``HYBRIDSIM_DEBUG`` is set.
    """
    parser = build_parser()
    stage = None
    try:
        args = parser.parse_args(argv)
        if not getattr(args, "command", None):
            parser.print_help()
            return 2
        stage = args.stage = Stage(args.command)
        _check_output_paths(args)
        return args.handler(args)
    except InputError as error:
        if error.key in _OPTION_NAMES and error.file is None:
            error = InputError(error.reason, key=_OPTION_NAMES[error.key])
        print(f"hybridsim: error: {_one_line(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except Exception as error:  # noqa: BLE001 -- the contract: internal failure is exit 1, one message
        if os.environ.get("HYBRIDSIM_DEBUG"):
            raise
        where = f" in {stage}" if stage is not None else ""
        recording = getattr(error, "recording", None)
        if recording and not isinstance(error, NumericalError):  # a NumericalError names it in its message
            where += f", recording {recording}"
        if isinstance(error, _numerical_failure_types()):
            kind = "numerical failure" if isinstance(error, (NumericalError, ArithmeticError)) else "internal failure"
            print(f"hybridsim: {kind}{where}: {_one_line(error)}", file=sys.stderr)
        else:
            print(f"hybridsim: internal error{where}: {type(error).__name__}: {_one_line(error)} "
                  f"(set HYBRIDSIM_DEBUG=1 for a traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
