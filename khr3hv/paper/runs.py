"""What the reproduction simulates: its sizes, the episodes on the four
grounds and on rougher and rougher ground, and the runner that reports their
progress."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

PRESETS = ("smooth-hard", "smooth-soft", "non-smooth-hard", "non-smooth-soft")
CONTROLLERS = ("table2", "open-loop")
BALANCES = ("none", "imu")
ADC_NOISE = 0.005  # [V] std of the ADC's input noise, as in the gait comparisons
LOG_NOISE = 0.002  # [V] the synthetic analyzer log's noise (an Arduino's ADC)


@dataclass(frozen=True, kw_only=True)
class Size:
    """How much is simulated: `seeds` episodes of `duration` [s] per ground,
    controller and balance for the claims and Figs. 4 and 5;
    `rough_seeds` a point at each RMS height in `amplitudes` [mm]."""

    seeds: int
    duration: float
    rough_seeds: int
    rough_duration: float
    amplitudes: tuple[float, ...]
    static_points: int  # forces in Fig. 3(a)

    @property
    def sim_seconds(self) -> float:
        """Simulated episode-seconds of the whole reproduction."""
        return self.seconds_with(CONTROLLERS)

    def seconds_with(self, controllers: Sequence[str]) -> float:
        """sim_seconds with these controllers in the roughness comparison."""
        claims = len(PRESETS) * len(BALANCES) * self.seeds * self.duration
        combos = len(combinations(controllers))
        rough = len(self.amplitudes) * combos * self.rough_seeds * self.rough_duration
        return claims + rough + 2 * 10.0  # + Fig. 6(f)'s two 10 s walks


def combinations(controllers: Sequence[str]) -> list[tuple[str, str]]:
    """(controller, balance) pairs: each with and without the balance layer
    where its config has one (an installed controller may not)."""
    out = []
    for c in controllers:
        out += [(c, b) for b in (BALANCES if _has_balance(c) else ("none",))]
    return out


def _has_balance(controller: str) -> bool:
    """Does the controller's config have the balance layer's fields."""
    from khr3hv import controllers

    cls = controllers.config_class(controller)
    return "balance" in {f.name for f in dataclasses.fields(cls)}


SIZES = {
    # 2 cores: 12.2 minutes measured (docs/paper.md)
    "default": Size(
        seeds=10,
        duration=20.0,
        rough_seeds=8,
        rough_duration=20.0,
        amplitudes=(0.0, 1.0, 2.0, 3.0, 4.0, 5.0),
        static_points=21,
    ),
    # the whole pipeline at a size that says little: CI, a first look
    "quick": Size(
        seeds=2,
        duration=8.0,
        rough_seeds=2,
        rough_duration=6.0,
        amplitudes=(0.0, 5.0),
        static_points=6,
    ),
}


class Runner:
    """Runs episodes and reports progress in simulated episode-seconds."""

    def __init__(self, total: float, nthread: int = 0, progress=None):
        self.total, self.nthread = total, nthread
        self.done = 0.0
        self.progress = progress  # callable(done) or None

    def run(self, cfg, seeds, trace: bool = False):
        from khr3hv import episode

        base, n = self.done, len(seeds)

        def tick(tk):
            if self.progress is not None and tk.k % 50 == 0:
                self.progress(base + tk.t * n)

        r = episode.run(
            cfg, seeds=list(seeds), trace=trace, nthread=self.nthread, on_tick=tick
        )
        self.done = base + cfg.duration * n
        if self.progress is not None:
            self.progress(self.done)
        return r


def gait_config(terrain, controller="table2", balance="none", duration=20.0):
    from khr3hv import episode
    from khr3hv.mcu import ADCConfig

    return episode.EpisodeConfig(
        terrain=terrain,
        controller=controller,
        controller_config={"balance": balance} if _has_balance(controller) else None,
        adc=ADCConfig(noise=ADC_NOISE),
        duration=duration,
    )


def ground_runs(runner: Runner, size: Size) -> dict:
    """(preset, balance) -> table2's EpisodeResult on seeds 0..seeds-1
    (traced without the balance layer, for Figs. 4 and 5)."""
    out = {}
    for bal in BALANCES:
        for name in PRESETS:
            cfg = gait_config(name, "table2", bal, size.duration)
            out[name, bal] = runner.run(cfg, range(size.seeds), trace=bal == "none")
    return out


def walk_log(runner: Runner, seed: int):
    """A 10 s table2 walk on smooth-soft ground with the analyzer's ADC
    noise (traced): the synthetic log of Fig. 6(f) and its simulated mate."""
    from khr3hv import episode
    from khr3hv.mcu import ADCConfig

    cfg = episode.EpisodeConfig(
        terrain="smooth-soft", duration=10.0, adc=ADCConfig(noise=LOG_NOISE)
    )
    return runner.run(cfg, [seed], trace=True)


def rough_ground(rms_mm: float, preset: str = "non-smooth-hard"):
    """The preset's height field with only its RMS height set [mm] (its
    height range six RMS heights, at least 20 mm): the ground of the fall
    rate against roughness."""
    from khr3hv import terrains

    rms = rms_mm * 1e-3
    return terrains.replace(
        terrains.get(preset), amplitude=rms, height_range=max(0.02, 6 * rms)
    )


def roughness(
    runner: Runner,
    size: Size,
    preset: str = "non-smooth-hard",
    controllers: Sequence[str] = CONTROLLERS,
) -> dict:
    """(controller, balance) -> fall rate at each RMS height of size.amplitudes
    on the preset's height field with only its RMS height varied."""
    rate = {k: [] for k in combinations(controllers)}
    for amp in size.amplitudes:
        ground = rough_ground(amp, preset)
        for ctl, bal in rate:
            cfg = gait_config(ground, ctl, bal, size.rough_duration)
            m = runner.run(cfg, range(size.rough_seeds)).metrics
            rate[ctl, bal].append(float(m["fell"].mean()))
    return rate


def half_rate(amps, rates) -> float:
    """The RMS height [mm] where the fall rate first reaches 0.5, linear
    between measured points; 0 if it starts there, inf if never."""
    for i, r in enumerate(rates):
        if r >= 0.5:
            if i == 0:
                return 0.0
            a0, a1, r0 = amps[i - 1], amps[i], rates[i - 1]
            return a0 + (0.5 - r0) / (r - r0) * (a1 - a0)
    return math.inf
