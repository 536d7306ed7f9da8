"""Command line (DESIGN.md section 9; the names are a contract).

Exit status: 0 done; 2 bad input (one message on stderr naming the file, line,
column or key, no traceback); 1 an internal failure.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from .errors import InputError, NumericalError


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


def _inputs(args):
    from .config import load_config
    from .inputs import FieldSchedule, SineMotion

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
    return config, motion, field


def _write_json(path, data):
    Path(path).write_text(json.dumps(data, indent=2, default=float) + "\n", encoding="utf-8")


def _command_simulate(args):
    from .solvers import simulate

    config, motion, field = _inputs(args)
    result = simulate(config, motion, field, method=args.method, duration_s=args.duration_s, dt_s=args.dt,
                      sample_hz=args.sample_hz)
    if args.csv_path:
        result.write_csv(args.csv_path)
    if args.json_path:
        _write_json(args.json_path, result.summary())
    if args.plot_path:
        result.plot(args.plot_path)
    print(f"{result.method}: loop area {result.loop_area_J:.6g} J (last cycle), peak force {result.peak_force_N:.6g} N, "
          f"{len(result.events)} mode changes, {result.steps} steps in {result.elapsed_s:.3g} s")
    for warning in result.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    return 0


def _command_compare(args):
    from .solvers import compare

    config, motion, field = _inputs(args)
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


def _command_demo(args):
    from .demo import run_demo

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
    demo = sub.add_parser("demo", help="the whole story on built-in data")
    demo.add_argument("--out", default="hybridsim-demo", help="output folder (default ./hybridsim-demo)")
    demo.set_defaults(handler=_command_demo)
    return parser


def main(argv=None):
    """Entry point of the ``hybridsim`` console script; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if not getattr(args, "command", None):
            parser.print_help()
            return 2
        return args.handler(args)
    except InputError as error:
        if error.key in _OPTION_NAMES and error.file is None:
            error = InputError(error.reason, key=_OPTION_NAMES[error.key])
        print(f"hybridsim: error: {error}", file=sys.stderr)
        return 2
    except NumericalError as error:
        print(f"hybridsim: numerical trouble: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except Exception as error:  # noqa: BLE001 -- the contract: internal failure is exit 1, one message
        if os.environ.get("HYBRIDSIM_DEBUG"):
            raise
        print(f"hybridsim: internal error: {type(error).__name__}: {error} (set HYBRIDSIM_DEBUG=1 for a traceback)",
              file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
