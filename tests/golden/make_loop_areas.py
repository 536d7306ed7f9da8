"""Regenerate ``loop_areas.json``: golden loop areas from the SciPy reference at tight tolerance.

The golden values are NOT produced by the code under test (techniques 1 and 2):
they come from :mod:`hybridsim.simulation.reference` -- ``solve_ivp`` (DOP853) at
``rtol = 1e-12``, integrated piecewise between located mode changes, so each
piece is smooth.  Run from the repository root:

    python tests/golden/make_loop_areas.py
"""

import datetime
import json
import pathlib

import numpy as np
import scipy

from hybridsim.model.config import nominal_config
from hybridsim.model.inputs import FieldSchedule, SineMotion
from hybridsim.simulation.methods import simulate

RTOL = 1e-12
CONDITIONS = [
    {"frequency_Hz": f, "field_kV_per_mm": e} for f in (1.0, 2.0, 3.0, 4.0) for e in (0.0, 1.0, 2.0, 5.0)
] + [{"frequency_Hz": 4.0, "field_kV_per_mm": "fig19"}]


def schedule_of(condition):
    if condition["field_kV_per_mm"] == "fig19":
        return FieldSchedule.square_wave(4.0, 0.0, 4.0, 1.5)
    return FieldSchedule.constant(condition["field_kV_per_mm"])


def duration_of(condition):
    return 1.5 if condition["field_kV_per_mm"] == "fig19" else 2.0 / condition["frequency_Hz"]


def main():
    rows = []
    for condition in CONDITIONS:
        result = simulate(nominal_config(), SineMotion(8e-3, condition["frequency_Hz"]), schedule_of(condition),
                          method="reference", duration_s=duration_of(condition), reference_rtol=RTOL)
        rows.append({**condition, "duration_s": duration_of(condition), "loop_window_s": list(result.loop_window_s),
                     "loop_area_J": result.loop_area_J, "dissipated_J": result.dissipated_J})
        print(condition, result.loop_area_J)
    data = {
        "how": "hybridsim.simulation.reference (scipy solve_ivp DOP853, piecewise between located mode changes) "
               f"at rtol={RTOL}; nominal rig preset; 8 mm sinusoid from rest; loop area over the last motion cycle",
        "scipy": scipy.__version__,
        "numpy": np.__version__,
        "made": datetime.date.today().isoformat(),
        "rows": rows,
    }
    path = pathlib.Path(__file__).with_name("loop_areas.json")
    path.write_text(json.dumps(data, indent=2) + "\n")


if __name__ == "__main__":
    main()
