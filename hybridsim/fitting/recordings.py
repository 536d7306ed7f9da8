"""Rig recordings: read, validate, convert units (docs/design.md section 4).

A recording is one test on the rig: time, piston displacement, force and the
control input (ER field, MR coil current or driver voltage), optionally the
temperature.  CSV format::

    # hybridsim recording v1
    # frequency_Hz: 2.0            <- optional "# key: value" metadata lines
    t_s,x_m,F_N,E_kV_per_mm
    0.000,0.000000,12.3,2.0

MATLAB ``.mat`` files hold the same names as variables (vectors of equal
length) and optional ``meta_<key>`` strings.  A recording set is a folder of
such files.  Every problem is refused with an :class:`InputError` naming the
file, line and column; nothing is dropped, clipped, repaired or guessed.  A
UTF-8 byte-order mark at the start (spreadsheet exports write one) is accepted.

Two kinds of doubtful force sample are told apart (docs/design.md section 4):

* **ruled out by physics** -- beyond :data:`FORCE_LIMIT_FACTOR` times the
  recording's median absolute force (the median taken as at least
  :data:`FORCE_SCALE_FLOOR_N`), or beyond :data:`FORCE_FLOAT_LIMIT_N`.  A load
  cell on a damper rig measures within a few times its test's typical force; a
  sample a thousand times the median is an overflow, a unit slip or a corrupt
  cell, and its square (every fit sums squared forces) would swamp or overflow
  the arithmetic.  Refused with an :class:`InputError`.
* **implausible** -- a lone sample more than :data:`SPIKE_SIGMAS` noise
  standard deviations off the line through its two neighbours, and many times
  further off than those neighbours move themselves.  It may be a glitch or a
  real knock; the recording is kept unchanged and the sample is listed in
  :attr:`Recording.warnings` (file and line) for the user to judge.

Units are converted on the way in: time to s, displacement to m, force to N,
field to kV/mm, temperature to K.  Velocity and acceleration are derived from
the measured displacement by the Savitzky-Golay smoothing differentiator of
:func:`hybridsim.model.inputs.smooth_derivatives`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hybridsim.errors import InputError
from hybridsim.model.control_signal import interpret_control
from hybridsim.model.inputs import SampledMotion, derivative_window

MAGIC = "# hybridsim recording v1"

#: column name -> (quantity, factor to the internal unit, internal unit)
COLUMNS = {
    "t_s": ("time", 1.0, "s"),
    "t_ms": ("time", 1e-3, "s"),
    "x_m": ("displacement", 1.0, "m"),
    "x_mm": ("displacement", 1e-3, "m"),
    "F_N": ("force", 1.0, "N"),
    "F_kN": ("force", 1e3, "N"),
    "E_kV_per_mm": ("control", 1.0, "kV_per_mm"),
    "E_V_per_m": ("control", 1e-6, "kV_per_mm"),
    "I_A": ("control", 1.0, "A"),
    "U_V": ("control", 1.0, "V"),
    "T_C": ("temperature", 1.0, "K"),  # + 273.15, applied below
    "T_K": ("temperature", 1.0, "K"),
}
REQUIRED = ("time", "displacement", "force", "control")

#: Largest relative deviation of a sampling interval from the median one.
SAMPLING_TOLERANCE = 0.01
#: Largest |displacement| accepted when the config gives no stroke, m.
DEFAULT_STROKE_M = 0.5
MIN_CYCLES = 2
#: A force beyond this many times the recording's median absolute force is ruled out by physics.
FORCE_LIMIT_FACTOR = 1e3
#: Smallest median absolute force the limit above is scaled from, N (a recording of almost nothing).
FORCE_SCALE_FLOOR_N = 1.0
#: Largest force magnitude accepted at all, N: its square and sums of squares stay finite in float64.
FORCE_FLOAT_LIMIT_N = 1e150
#: A lone force sample this many noise standard deviations off its neighbours' line is reported
#: (white noise of 1e6 samples stays within ~5; a "20-sigma" glitch is well beyond).
SPIKE_SIGMAS = 10.0
#: ... and only if it is this many times further off than its neighbours' own steps (so the corner
#: of a smooth or filtered force at a reversal, a large deviation where noise is tiny, is no spike).
SPIKE_LOCAL_FACTOR = 3.0
#: Spikes listed one by one in the warnings; the rest are counted.
SPIKES_LISTED = 10


@dataclass(frozen=True)
class Recording:
    """One validated test, in SI units (control in its own unit).

    Attributes
    ----------
    path : str
    t_s, x_m, force_N, control : ndarray, shape (n,)
    control_unit : str
        ``"kV_per_mm"``, ``"A"`` or ``"V"``.
    temperature_K : ndarray or None
    metadata : dict of str
        The ``# key: value`` lines.
    sample_interval_s : float
        Median sampling interval.
    cycles : float
        Number of displacement cycles (from zero crossings of the mean-removed displacement).
    warnings : tuple of str
        Implausible but possible samples, and a metadata frequency the motion
        contradicts, each naming the file and line (kept as recorded: the user
        decides).
    """

    path: str
    t_s: np.ndarray
    x_m: np.ndarray
    force_N: np.ndarray
    control: np.ndarray
    control_unit: str
    temperature_K: np.ndarray | None
    metadata: dict = field(default_factory=dict)
    sample_interval_s: float = float("nan")
    cycles: float = float("nan")
    warnings: tuple = ()

    @property
    def name(self):
        return Path(self.path).name

    @property
    def frequency_Hz(self):
        """From metadata ``frequency_Hz`` when given (checked when read), else from the zero crossings."""
        if "frequency_Hz" in self.metadata:
            return metadata_frequency(self.metadata["frequency_Hz"])
        return self.cycles / (self.t_s[-1] - self.t_s[0])

    @property
    def control_level(self):
        """The control value if it is constant over the test, else None.

        A measured column that carries noise about one level (no switch, no ramp beyond its
        deadband, :meth:`control_signal`) is constant at that level's mean.
        """
        if np.all(self.control == self.control[0]):
            return float(self.control[0])
        signal = self.control_signal()
        return float(signal.values[0]) if signal.values.size == 1 else None

    def motion(self, *, window=None):
        """The measured motion, smoothed and differentiated (:class:`SampledMotion`).

        The default Savitzky-Golay window and order are matched to the recording's displacement
        noise (:func:`~hybridsim.model.inputs.derivative_window`), between 1/10 and 1/2 of the
        motion period.  The 1/10 floor keeps displacement noise near the fluid column's resonances
        (~100 Hz) from driving the model; above it the window grows with the noise.  Noise the
        window lets through is an errors-in-variables problem: the model's force follows it where
        the measured force does not.  On a truth-generator null with white displacement noise of
        0.26 % of the amplitude, a fixed 1/10-period cubic left a baseline weighted residual of
        2.0x the force-noise floor (its sum of squares), and a smoothing of the model force
        (``recorder_filter``) gained 12 % and passed as physics; matched to the noise (quintic,
        about half a period there) the baseline leaves 1.15x and the filter gains 0.8 %.  In the
        half window at each end, where the long window cannot centre, a fit of at most 1/3 period
        takes over (a quintic over half a period extrapolates to 2e-2 of the velocity amplitude
        at the last sample; this keeps the old end error, 2.3e-3).
        """
        if window is None:
            per_period = 1.0 / (self.frequency_Hz * self.sample_interval_s)
            shortest = max(7, int(per_period / 10) | 1)
            longest = max(shortest, int(per_period / 2) | 1)
            window, order = derivative_window(self.t_s, self.x_m, shortest=shortest, longest=longest)
            edge = min(window, max(shortest, int(per_period / 3) | 1))
            return SampledMotion.from_samples(self.t_s, self.x_m, window=window, polyorder=order, edge_window=edge)
        return SampledMotion.from_samples(self.t_s, self.x_m, window=window)

    def control_signal(self):
        """The control column read as a measured signal (:class:`~hybridsim.model.control_signal.ControlSignal`).

        Noise level, deadband, steps, ramps and overshoots; ``.summary`` is one
        line for a report.  Computed once per recording.
        """
        cached = self.__dict__.get("_control_signal")
        if cached is None:
            cached = interpret_control(self.t_s, self.control)
            object.__setattr__(self, "_control_signal", cached)  # frozen: a cache, not a field
        return cached

    def schedule(self):
        """The control column as a right-continuous schedule (docs/design.md sections 4 and 5).

        The column is a measured signal (:meth:`control_signal`): plateaus at the
        mean of their samples, real switches at the first sample of the new level
        (that sample carries it), ramps followed at the sample clock along their
        fitted line (stairs marked not ``guarded``).  A column without noise gives
        every change as a switch at its sample, as recorded.
        """
        # a recording's switches fall on its own sample clock: no rate check (that is for user schedules)
        return self.control_signal().schedule()


def _fail(message, path, line=None, column=None):
    raise InputError(message, file=path, line=line, column=column)


def _parse_header(names, path, line):
    roles = {}
    for index, name in enumerate(names):
        if name not in COLUMNS:
            known = ", ".join(COLUMNS)
            separator = next((mark for mark in (";", "\t", "|") if mark in name), None)
            if separator is not None:
                # a spreadsheet's export in a locale with decimal commas separates by ';' (or by tabs)
                shown = {"\t": "tabs", ";": "';'", "|": "'|'"}[separator]
                _fail(f"the header is separated by {shown}: a hybridsim recording separates its columns by commas "
                      f"and writes decimals with a point (e.g. t_s,x_m,F_N,E_kV_per_mm)", path, line, index + 1)
            _fail(f"unknown column or unit {name!r} (known: {known})", path, line, index + 1)
        quantity = COLUMNS[name][0]
        if quantity in roles:
            _fail(f"two {quantity} columns ({names[roles[quantity]]!r} and {name!r})", path, line, name)
        roles[quantity] = index
    for quantity in REQUIRED:
        if quantity not in roles:
            hint = {"time": "t_s or t_ms", "displacement": "x_m or x_mm", "force": "F_N or F_kN",
                    "control": "E_kV_per_mm, E_V_per_m, I_A or U_V"}[quantity]
            _fail(f"missing {quantity} column ({hint})", path, line)
    return roles


def read_csv(path):
    """Parse a recording CSV: (columns dict name -> ndarray, metadata, data line numbers, header line)."""
    path = str(path)
    try:
        # utf-8-sig: a leading byte-order mark (spreadsheet exports) is not part of the magic line
        text = Path(path).read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        _fail("recording not found", path)
    except (OSError, UnicodeDecodeError) as error:
        _fail(f"cannot read as text: {error}", path)
    lines = text.splitlines()
    if not lines or lines[0].strip() != MAGIC:
        _fail(f"not a hybridsim recording: the first line must be {MAGIC!r}", path, 1)
    metadata = {}
    metadata_lines = {}
    header = None
    rows = []
    numbers = []
    for number, raw in enumerate(lines[1:], start=2):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            if header is not None:
                _fail("comment line among the data", path, number)
            body = line[1:].strip()
            if ":" in body:
                key, value = body.split(":", 1)
                metadata[key.strip()] = value.strip()
                metadata_lines[key.strip()] = number
            continue
        cells = [cell.strip() for cell in line.split(",")]
        if header is None:
            # judged before the rows, so a file in another format is named by its header, not by its first row
            roles = _parse_header(cells, path, number)
            header = (cells, number)
            continue
        if len(cells) != len(header[0]):
            _fail(f"{len(cells)} cells, the header has {len(header[0])}", path, number)
        rows.append(cells)
        numbers.append(number)
    if header is None:
        _fail("no header line (e.g. t_s,x_m,F_N,E_kV_per_mm)", path)
    names, header_line = header
    if not rows:
        _fail("no data rows", path, header_line)
    columns = {}
    for index, name in enumerate(names):
        values = np.empty(len(rows))
        for r, cells in enumerate(rows):
            try:
                value = _decimal_number(cells[index])
            except ValueError:
                _fail(f"not a number: {cells[index]!r}", path, numbers[r], name)
            if not math.isfinite(value):
                _fail(f"not finite: {cells[index]!r}", path, numbers[r], name)
            values[r] = value
        columns[name] = values
    return columns, roles, names, metadata, numbers, metadata_lines


def _decimal_number(text):
    """``float(text)`` for a plain ASCII decimal literal; ValueError for anything else.

    Python's ``float`` also reads digit-group underscores (``6_60.1`` as 660.1) and
    non-ASCII digits; in a recording those are a corrupt or mistyped cell, not a number.
    """
    if "_" in text or not text.isascii():
        raise ValueError(text)
    return float(text)


def read_mat(path):
    """Parse a MATLAB recording (same variable names as the CSV columns)."""
    from scipy.io import loadmat

    path = str(path)
    try:
        data = loadmat(path, squeeze_me=True)
    except Exception as error:  # scipy raises several types for a file that is not MAT
        _fail(f"not a readable MATLAB file: {error}", path)
    names = [key for key in data if not key.startswith("__") and not key.startswith("meta_")]
    metadata = {key[5:]: str(data[key]) for key in data if key.startswith("meta_")}
    roles = _parse_header(names, path, None)
    columns = {}
    length = None
    for name in names:
        values = np.atleast_1d(np.asarray(data[name], dtype=float)).ravel()
        if length is None:
            length = values.size
        if values.size != length:
            _fail(f"{values.size} values, other variables have {length}", path, None, name)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            _fail(f"not finite at element {bad[0] + 1}", path, None, name)
        columns[name] = values
    numbers = list(range(1, (length or 0) + 1))  # element numbers stand in for line numbers
    return columns, roles, names, metadata, numbers, {}


def read_recording(path, *, config=None):
    """Read and validate one recording (CSV or ``.mat``).

    Parameters
    ----------
    path : str or Path
    config : RigConfig, optional
        Checks the control unit and the rated control range, and the stroke.

    Raises
    ------
    InputError
        Naming the file, line and column of the first problem.
    """
    path = str(path)
    if path.lower().endswith(".mat"):
        columns, roles, names, metadata, numbers, metadata_lines = read_mat(path)
        where = "element"
    else:
        columns, roles, names, metadata, numbers, metadata_lines = read_csv(path)
        where = "line"
    scaled = {}
    for quantity, index in roles.items():
        name = names[index]
        values = columns[name] * COLUMNS[name][1]
        if name == "T_C":
            values = values + 273.15
        scaled[quantity] = values
    time_name = names[roles["time"]]
    t = scaled["time"]
    if t.size < 4:
        _fail(f"only {t.size} samples", path)
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0.0)
    if bad.size:
        _fail(f"time not strictly increasing ({t[bad[0]]:g} then {t[bad[0] + 1]:g} s)", path, numbers[bad[0] + 1], time_name)
    interval = float(np.median(steps))
    uneven = np.flatnonzero(np.abs(steps - interval) > SAMPLING_TOLERANCE * interval)
    if uneven.size:
        i = uneven[0]
        _fail(f"uneven sampling: interval {steps[i]:g} s against the median {interval:g} s "
              f"(tolerance {SAMPLING_TOLERANCE:.0%})", path, numbers[i + 1], time_name)
    control_name = names[roles["control"]]
    unit = COLUMNS[control_name][2]
    x = scaled["displacement"]
    if config is not None:
        damper = config.damper()
        if unit != damper.control_unit:
            _fail(f"control column {control_name!r} is in {unit}, the config's control is in {damper.control_unit}",
                  path, None, control_name)
        over = np.flatnonzero(np.abs(scaled["control"]) > damper.control_max)
        if over.size:
            i = over[0]
            _fail(f"control {columns[control_name][i]:g} is beyond the config's rated range "
                  f"(|u| <= {damper.control_max:g} {unit})", path, numbers[i], control_name)
    stroke = DEFAULT_STROKE_M
    far = np.flatnonzero(np.abs(x) > stroke)
    if far.size:
        i = far[0]
        _fail(f"displacement {x[i]:g} m is beyond the stroke (|x| <= {stroke:g} m): wrong unit?",
              path, numbers[i], names[roles["displacement"]])
    cycles = count_cycles(t, x)
    if cycles < MIN_CYCLES:
        _fail(f"only {cycles:g} displacement cycles; at least {MIN_CYCLES} are needed", path)
    force_name = names[roles["force"]]
    _check_force_is_physical(scaled["force"], path, numbers, force_name, where)
    spikes = _force_spike_warnings(scaled["force"], path, numbers, force_name, where)
    spikes = tuple(spikes) + tuple(_check_metadata_frequency(metadata, metadata_lines, path, cycles / (t[-1] - t[0]),
                                                             interval))
    return Recording(
        path=path,
        t_s=np.ascontiguousarray(t),
        x_m=np.ascontiguousarray(x),
        force_N=np.ascontiguousarray(scaled["force"]),
        control=np.ascontiguousarray(scaled["control"]),
        control_unit=unit,
        temperature_K=scaled.get("temperature"),
        metadata=metadata,
        sample_interval_s=interval,
        cycles=cycles,
        warnings=spikes,
    )


#: A metadata frequency this far from the displacement's zero-crossing frequency (ratio) is reported.
FREQUENCY_METADATA_RATIO = 1.25


def metadata_frequency(text):
    """The number of a ``frequency_Hz`` metadata value (``"2.5"``, or ``"2.5 Hz"`` with the key's own unit), Hz; NaN if none."""
    number = text[:-2].rstrip() if text.endswith("Hz") else text
    try:
        return _decimal_number(number)
    except ValueError:
        return math.nan


def _check_metadata_frequency(metadata, metadata_lines, path, crossing_frequency_Hz, interval_s):
    """Refuse a ``frequency_Hz`` metadata value that is not a positive finite number; report one the motion contradicts.

    The value replaces the zero-crossing frequency wherever the fit and the diagnosis need a
    test's frequency (the recorder filter's window, the stiffness's reversals), so a value
    that is not a frequency, or one at or above the sampling's Nyquist frequency (a motion no
    sample could show), is refused, naming the line and the key; one more than
    :data:`FREQUENCY_METADATA_RATIO` from the displacement's own crossing frequency is used as
    given and listed in the recording's warnings.
    """
    if "frequency_Hz" not in metadata:
        return []
    text = metadata["frequency_Hz"]
    line = metadata_lines.get("frequency_Hz")
    value = metadata_frequency(text)
    if not (math.isfinite(value) and value > 0.0):
        raise InputError(f"metadata frequency_Hz must be a positive finite number of Hz, got {text!r}",
                         file=path, line=line, key="frequency_Hz")
    if value >= 0.5 / interval_s:
        raise InputError(f"metadata frequency_Hz {value:g} Hz is at or above the sampling's Nyquist frequency "
                         f"({0.5 / interval_s:g} Hz): not the frequency of this motion", file=path, line=line,
                         key="frequency_Hz")
    ratio = value / crossing_frequency_Hz if crossing_frequency_Hz > 0.0 else math.inf
    if not (1.0 / FREQUENCY_METADATA_RATIO <= ratio <= FREQUENCY_METADATA_RATIO):
        where = f"line {line}" if line is not None else "metadata"
        return [f"{path}, {where}: frequency_Hz {value:g} Hz from the metadata, the displacement's zero crossings give "
                f"{crossing_frequency_Hz:.4g} Hz; the metadata's value is used"]
    return []


def _check_force_is_physical(force_N, path, numbers, column, where):
    """Refuse the first force sample that physics rules out (see the module docstring)."""
    scale = max(float(np.median(np.abs(force_N))), FORCE_SCALE_FLOOR_N)
    limit = min(FORCE_LIMIT_FACTOR * scale, FORCE_FLOAT_LIMIT_N)
    beyond = np.flatnonzero(np.abs(force_N) > limit)
    if beyond.size:
        i = int(beyond[0])
        why = (f"{FORCE_LIMIT_FACTOR:g} x the recording's median |F| of {scale:.4g} N" if limit < FORCE_FLOAT_LIMIT_N
               else "the largest force whose square a fit can sum")
        _fail(f"force {force_N[i]:.6g} N is not a physical sample: beyond {limit:.3g} N ({why}); "
              "a corrupt cell or a unit slip?", path, numbers[i], column)


def _force_spike_warnings(force_N, path, numbers, column, where):
    """Warnings for lone force samples far off the line through their neighbours (nothing is changed).

    For sample i the deviation ``F[i] - (F[i-1] + F[i+1]) / 2`` is the height of
    a lone spike, and for white noise of standard deviation s it has standard
    deviation ``sqrt(1.5) s``; s is estimated robustly from all samples (1.4826
    x the median absolute deviation, divided by sqrt(1.5)).  A sample is
    reported when its deviation exceeds :data:`SPIKE_SIGMAS` s, exceeds both
    neighbours' deviations, and exceeds :data:`SPIKE_LOCAL_FACTOR` times how
    far the neighbours move themselves: their own steps ``|F[i-1] - F[i-2]|``,
    ``|F[i+2] - F[i+1]|`` (large at the corner of a smooth force at a reversal)
    and their difference ``|F[i+1] - F[i-1]|`` (large across a field step's jump).
    """
    if force_N.size < 5:
        return ()
    deviation = np.abs(force_N[1:-1] - 0.5 * (force_N[:-2] + force_N[2:]))
    signed = force_N[1:-1] - 0.5 * (force_N[:-2] + force_N[2:])
    noise = 1.4826 * float(np.median(np.abs(signed - np.median(signed)))) / math.sqrt(1.5)
    if not noise > 0.0:
        return ()  # a force column without noise (constant, or written by formula): nothing to judge against
    steps = np.abs(np.diff(force_N))
    # neighbours' own steps for the samples 1 .. n-2: left |F[i-1] - F[i-2]|, right |F[i+2] - F[i+1]|
    left = np.concatenate([[0.0], steps[:-2]])
    right = np.concatenate([steps[2:], [0.0]])
    across = np.abs(force_N[2:] - force_N[:-2])
    padded = np.concatenate([[0.0], deviation, [0.0]])
    lone = ((deviation > SPIKE_SIGMAS * noise) & (deviation > padded[:-2]) & (deviation > padded[2:])
            & (deviation > SPIKE_LOCAL_FACTOR * np.maximum(np.maximum(left, right), across)))
    index = np.flatnonzero(lone) + 1  # sample index in the recording
    warnings = [f"{path}, {where} {numbers[i]}, column {column}: force {force_N[i]:.6g} N is a lone spike, "
                f"{deviation[i - 1] / noise:.0f} noise standard deviations off its neighbours' line; kept as recorded"
                for i in index[:SPIKES_LISTED]]
    if index.size > SPIKES_LISTED:
        warnings.append(f"{path}: {index.size - SPIKES_LISTED} more lone force spikes beyond {SPIKE_SIGMAS:g} "
                        f"noise standard deviations")
    return tuple(warnings)


#: Half-width of the band a displacement must cross to count as a zero crossing, as a share of
#: its half range (1st to 99th percentile): sensor noise dithering about zero is not a crossing.
CROSSING_BAND = 0.1


def count_cycles(t, x):
    """Displacement cycles in a test: duration times the zero-crossing frequency.

    A crossing is counted with hysteresis (a Schmitt trigger): the mean-removed
    displacement must pass from below ``-b`` to above ``+b`` or back, ``b`` being
    :data:`CROSSING_BAND` of its half range, so noise that dithers about zero near
    a crossing counts once (without the band, a 2.97 Hz test of the truth generator, its
    displacement noise 0.1-0.3 % of the amplitude, read 4.28 Hz).  The frequency is taken between the first and last crossings of each
    direction (each crossing time interpolated where the signal passes its band's edge),
    so a test that starts at a crossing is not over-counted.
    """
    centred = x - np.mean(x)
    band = CROSSING_BAND * 0.5 * float(np.percentile(centred, 99) - np.percentile(centred, 1))
    outside = np.flatnonzero(np.abs(centred) > band)
    if outside.size < 2:
        return 0.0
    side = np.sign(centred[outside])
    flips = outside[1:][side[1:] != side[:-1]]  # first sample beyond the band on the new side
    if flips.size < 2:
        return flips.size / 2.0
    edge = np.sign(centred[flips]) * band
    before = flips - 1
    times = t[before] + (edge - centred[before]) / (centred[flips] - centred[before]) * (t[flips] - t[before])
    rising = centred[flips] > 0.0
    periods, spans = 0, 0.0
    for direction in (rising, ~rising):
        chosen = times[direction]
        if chosen.size >= 2:
            periods += chosen.size - 1
            spans += float(chosen[-1] - chosen[0])
    if periods == 0:  # one crossing each way: half a cycle apart
        return flips.size / 2.0
    return float(periods / spans * (t[-1] - t[0]))


#: The files a recording set is read from.
RECORDING_SUFFIXES = (".csv", ".mat")


def read_recording_set(folder, *, config=None):
    """Read every ``*.csv`` and ``*.mat`` in ``folder`` (sorted by name).

    Raises
    ------
    InputError
        An empty folder, a folder that does not exist, or any bad file (its
        own message); other files in the folder are refused too, and so is a
        subfolder holding ``.csv`` or ``.mat`` files, so nothing is silently left
        out (hidden files, such as ``.DS_Store``, and other subfolders, such as
        an output's ``figures/``, are skipped).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError("recording set folder not found", file=folder)
    files = sorted(p for p in folder.iterdir() if not p.name.startswith("."))
    recordings = []
    for path in files:
        if path.is_dir():
            # an output folder (figures/) is skipped; one holding recordings would be left out unseen
            held = sorted(q.name for q in path.iterdir() if q.suffix.lower() in RECORDING_SUFFIXES and not q.name.startswith("."))
            if held:
                raise InputError(f"a subfolder holding recordings ({', '.join(held[:3])}{', ...' if len(held) > 3 else ''}): "
                                 "a set is read from one folder, so these would be left out; move them up, or give "
                                 "the subfolder as the set", file=path)
            continue
        if path.suffix.lower() not in RECORDING_SUFFIXES:
            if path.name in ("LICENSE", "README.md", "README", "config.toml"):
                continue
            raise InputError("not a recording (expected .csv or .mat)", file=path)
        recordings.append(read_recording(path, config=config))
    if not recordings:
        raise InputError("no recordings (.csv or .mat) in the folder", file=folder)
    units = {r.control_unit for r in recordings}
    if len(units) > 1:
        raise InputError(f"the recordings mix control units ({', '.join(sorted(units))})", file=folder)
    return recordings


def write_recording(path, t_s, x_m, force_N, control, *, control_column="E_kV_per_mm", metadata=None, digits=9):
    """Write a recording CSV (SI columns ``t_s, x_m, F_N`` and the control column)."""
    with open(path, "w", encoding="utf-8") as handle:
        handle.write(MAGIC + "\n")
        for key, value in (metadata or {}).items():
            handle.write(f"# {key}: {value}\n")
        handle.write(f"t_s,x_m,F_N,{control_column}\n")
        for row in zip(t_s, x_m, force_N, control):
            handle.write(",".join(f"{v:.{digits}g}" for v in row) + "\n")
