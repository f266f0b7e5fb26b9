"""The paper's Fig. 3 analogues for the default FlexiForce preset, simulated
(the figure `khr3hv reproduce` draws as fig3_sensor.png):

(a) readout voltage V_out against static force 0..20 N: a block pressed onto
    the floor with a known force, V_out read once the sensor has settled,
    beside the closed-form static response;
(b) the transduced voltages over time under a periodic 0..20 N force.

Usage: python scripts/sensor_fig3.py [--out docs/sensor_fig3.png]
"""

import argparse
from pathlib import Path

from khr3hv import paper


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/sensor_fig3.png"))
    args = ap.parse_args()
    r = paper.fig3(args.out)
    print(
        f"wrote {args.out}; max |V_out sim - closed form| over 0..20 N: "
        f"{r['max_error_v']:.2e} V"
    )


if __name__ == "__main__":
    main()
