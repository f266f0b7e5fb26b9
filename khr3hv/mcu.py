"""The micro-computer in front of the gait controller: an ADC that samples
each foot sensor's readout voltage V_out once per control period.

Defaults: 10 bit over 0..5 V (Arduino Uno; the RCB-3 read its AD as 1024
counts over 5 V, docs/references.md), 10 ms period. Optional Gaussian noise
[V] is added before quantisation; each simulation of a batch draws from its
own seed, so an episode's noise does not depend on the batch it runs in.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from khr3hv.fields import Limit, check, field

_BLOCK = 1024  # samples drawn per refill: keeps the per-sim loop off the hot path


@dataclass(kw_only=True, frozen=True)
class ADCConfig:
    """bits: resolution; full_scale [V]: input range 0..full_scale;
    period [s]: sampling (= control) period; noise [V]: std of Gaussian noise
    added to V_out before quantisation."""

    bits: int = field(10, Limit(int, 1, 24, help="ADC resolution (Arduino Uno: 10)"))
    full_scale: float = field(
        5.0, Limit(float, 0.0, 50.0, lo_open=True, unit="V", help="input range 0..")
    )
    # at least one 1 ms physics step, at most 1 s
    period: float = field(
        0.01,
        Limit(float, 0.001, 1.0, unit="s", help="sampling (= control) period"),
    )
    noise: float = field(
        0.0, Limit(float, 0.0, 1.0, unit="V", help="Gaussian noise std on V_out")
    )

    def __post_init__(self) -> None:
        check(self)

    @property
    def levels(self) -> int:
        return 1 << self.bits

    @property
    def lsb(self) -> float:
        """Volts per count."""
        return self.full_scale / self.levels


def seed_list(seed: int | Sequence[int], nsim: int) -> list[int]:
    """One seed per simulation: an int for all, or a sequence of nsim."""
    seeds = [seed] * nsim if isinstance(seed, int | np.integer) else list(seed)
    if len(seeds) != nsim:
        raise ValueError(f"{len(seeds)} seeds for nsim = {nsim}")
    return [int(s) for s in seeds]


class NoiseStream:
    """Normal draws (nsim, width) per sample, standard ones times `std`
    (a number or one per column), each simulation from its own generator,
    refilled in blocks: the per-sim loop and the scaling stay off the
    per-tick path."""

    def __init__(self, rngs: list, width: int, std: float | np.ndarray = 1.0):
        self.rngs, self.width, self.std = rngs, width, std
        self.block = np.zeros((len(rngs), 0, width))
        self.k = 0

    def draw(self) -> np.ndarray:
        if self.k >= self.block.shape[1]:
            shape = (_BLOCK, self.width)
            self.block = np.stack([r.standard_normal(shape) for r in self.rngs])
            self.block *= self.std
            self.k = 0
        self.k += 1
        return self.block[:, self.k - 1]


class MCU:
    """ADC sampling for nsim simulations x nchannel inputs.

    read(v_out) -> (counts, volts): counts = floor(V / lsb) clipped to
    0..levels-1 (an Arduino's analogRead), volts = counts * lsb.
    """

    def __init__(
        self,
        config: ADCConfig | None = None,
        *,
        nsim: int = 1,
        nchannel: int = 2,
        seed: int | Sequence[int] = 0,
    ):
        self.config = config or ADCConfig()
        self.nsim, self.nchannel = nsim, nchannel
        self.seeds = seed_list(seed, nsim)
        self.reset()

    def reset(self) -> None:
        rngs = [np.random.default_rng(s) for s in self.seeds]
        self._noise = NoiseStream(rngs, self.nchannel, self.config.noise)

    def quantize(self, v: np.ndarray) -> np.ndarray:
        c = self.config
        counts = np.floor(np.asarray(v, dtype=float) / c.lsb)
        np.minimum(np.maximum(counts, 0, out=counts), c.levels - 1, out=counts)
        return counts.astype(np.int64)

    def to_volts(self, counts: np.ndarray) -> np.ndarray:
        return np.asarray(counts, dtype=float) * self.config.lsb

    def read(self, v_out: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sample V_out (nsim, nchannel) [V]: (counts, sampled volts)."""
        v = np.asarray(v_out, dtype=float)
        if v.shape != (self.nsim, self.nchannel):
            raise ValueError(
                f"v_out has shape {v.shape}; expected ({self.nsim}, {self.nchannel})"
            )
        if self.config.noise > 0:
            v = v + self._noise.draw()
        counts = self.quantize(v)
        return counts, self.to_volts(counts)
