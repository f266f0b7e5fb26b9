"""Make the synthetic example data under examples/data/ and the analyzer
stream fixture (tests/fixtures/analyzer_stream.csv). Every file says in its
header that it is synthetic and lists the values used to make it.

- fit_static_synthetic.csv: a force-voltage table of the sensor model with
  "true" r0, pi, kn chosen from the datasheet facts (R0 > 1 MOhm, Fig. 3
  range 0-20 N), 3 mV Gaussian voltmeter noise.
- fit_dynamic_synthetic.csv: the model's response (eq. 1) to force steps
  sampled at 1 MHz, "true" ms, bs too, 3 mV noise.
- analyzer_walk_synthetic.csv: the firmware's stream format, made from a
  10 s simulated walk (table2 gait, smooth-soft ground) with 2 mV ADC noise.

Existing files are never overwritten: delete them first to remake them.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "examples" / "data"
FIXTURE = ROOT / "tests" / "fixtures" / "analyzer_stream.csv"
SEED = 20180101
STATIC_TRUTH = {"r0": 1.5e6, "pi": 1.4e-6, "kn": 4.0e17}
DYNAMIC_TRUTH = {**STATIC_TRUTH, "ms": 3.0e-5, "bs": 17.0}
NOISE_V = 0.003
T_OFFSET_US = 4_294_000_000  # near the micros() wrap: the fixture crosses it


def _truth_line(truth: dict) -> str:
    return "# truth " + " ".join(f"{k}={v!r}" for k, v in truth.items())


def _write(path: Path, lines: list[str]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with open(path, "x", encoding="ascii", newline="\n") as f:
            f.write("\n".join(lines) + "\n")
    except FileExistsError:
        print(f"kept existing {path.relative_to(ROOT)}", file=sys.stderr)
        return
    print(f"wrote {path.relative_to(ROOT)}")


def static_table() -> list[str]:
    from khr3hv.hardware.fit import model_static
    from khr3hv.sensor import SensorParams

    rng = np.random.default_rng([SEED, 1])
    p = SensorParams(**STATIC_TRUTH)
    force = np.repeat(np.arange(0.0, 20.5, 1.0), 3)
    v = model_static(p, force) + rng.normal(0, NOISE_V, force.shape)
    head = [
        "# SYNTHETIC data made by scripts/make_example_data.py, not a measurement:",
        "# the khr3hv sensor model (default a201-khr3hv preset except the truth",
        f"# values below) at rest, plus {NOISE_V} V Gaussian noise.",
        _truth_line(STATIC_TRUTH),
        "force_n,v_out",
    ]
    return head + [f"{f:.3f},{x:.5f}" for f, x in zip(force, v, strict=True)]


def dynamic_series() -> list[str]:
    from khr3hv.hardware.fit import model_dynamic
    from khr3hv.sensor import SensorParams

    rng = np.random.default_rng([SEED, 2])
    p = SensorParams(**DYNAMIC_TRUTH)
    t = np.arange(0, 300) * 1e-6
    force = np.interp(t, [0, 20e-6, 22e-6, 150e-6, 152e-6, 1], [0, 0, 10, 10, 5, 5])
    v = model_dynamic(p, t, force) + rng.normal(0, NOISE_V, t.shape)
    head = [
        "# SYNTHETIC data made by scripts/make_example_data.py, not a measurement:",
        "# the khr3hv sensor model (eq. 1, RK4) under force steps sampled at",
        f"# 1 MHz, plus {NOISE_V} V Gaussian noise; other fields as a201-khr3hv.",
        _truth_line(DYNAMIC_TRUTH),
        "t_s,force_n,v_out",
    ]
    rows = [f"{a:.7f},{f:.4f},{x:.5f}" for a, f, x in zip(t, force, v, strict=True)]
    return head + rows


def walk_stream() -> tuple[list[str], list[str]]:
    from khr3hv import episode, paper
    from khr3hv.mcu import ADCConfig

    cfg = episode.EpisodeConfig(
        terrain="smooth-soft", duration=10.0, adc=ADCConfig(noise=0.002)
    )
    r = episode.run(cfg, seeds=[1], trace=True, nthread=1)
    stream = paper.firmware_rows(r, T_OFFSET_US)  # banner, header, rows
    m = r.per_episode()[0]
    walk = [
        "# SYNTHETIC log made by scripts/make_example_data.py, not a measurement:",
        "# a simulated 10 s table2 walk on smooth-soft ground (seed 1), its ADC",
        "# counts with 2 mV noise in the firmware's stream format. Simulation",
        f"# summary: steps={m['steps']} mean_step_s={m['mean_step_s']:.4g}",
        *stream,
    ]
    # the fixture is exactly what the firmware prints: banner, header, rows
    fixture = stream[: 2 + 120]
    return walk, fixture


def main() -> int:
    _write(DATA / "fit_static_synthetic.csv", static_table())
    _write(DATA / "fit_dynamic_synthetic.csv", dynamic_series())
    walk, fixture = walk_stream()
    _write(DATA / "analyzer_walk_synthetic.csv", walk)
    _write(FIXTURE, fixture)
    return 0


if __name__ == "__main__":
    sys.exit(main())
