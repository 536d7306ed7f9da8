"""Seed Fig. 10: the damper function chi and its inverse at 0, 1, 2, 3 kV/mm (nominal rig)."""

import sys
from pathlib import Path

from hybridsim.model.config import nominal_config
from hybridsim.plots import plot_damper_functions


def main(out="examples/output"):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "fig10_damper_functions.png"
    plot_damper_functions(nominal_config().damper(), path)
    print(f"wrote {path}")
    return [path]


if __name__ == "__main__":
    main(*sys.argv[1:])
