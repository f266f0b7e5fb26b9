"""Height-field terrains: Gaussian-correlated rough ground and height maps
read from an image or an array."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from khr3hv.fields import Limit, Text, field

from ._base import Terrain


@dataclass(kw_only=True)
class Rough(Terrain):
    """Gaussian-correlated random height field.

    amplitude: RMS height [m] about the mean (the mean surface is z = 0).
    correlation_length: l [m] of the autocorrelation C(r) = a^2 exp(-r^2/l^2),
      so C falls to 1/e of its peak at a horizontal lag r = l.
    cell_size: height-field grid spacing [m] (<= l / 4).
    height_range: vertical range [m] of the height field, centred on z = 0;
      amplitude must be <= height_range / 6 (peaks beyond +-3 RMS are clipped).
    flat_start: the ground is flat at z = 0 for x <= flat_start [m] (blended
      to the rough field over one correlation length beyond it), so a robot
      started at the origin with its feet at z = 0 is not launched out of
      the bumps; the KHR-3HV's toes are at x = 0.054 m.
    """

    kind: ClassVar[str] = "rough"
    seeded: ClassVar[bool] = True
    seed_sets_heights: ClassVar[bool] = True
    amplitude: float = field(
        0.002, Limit(float, 0.0, None, unit="m", help="RMS height, <= height_range / 6")
    )
    correlation_length: float = field(
        0.03,
        Limit(float, 0.0, None, lo_open=True, unit="m", help="l, <= min(extent) / 4"),
    )
    cell_size: float = field(
        0.005,
        Limit(float, 0.0005, None, unit="m", help="grid spacing, <= l / 4"),
    )
    height_range: float = field(
        0.02,
        Limit(
            float, 0.0, 1.0, lo_open=True, unit="m", help="vertical range about z = 0"
        ),
    )
    flat_start: float = field(
        0.05, Limit(float, 0.0, None, unit="m", help="flat at z = 0 up to this x")
    )

    def validate(self) -> None:
        x1 = self.center[0] + self.extent[0] / 2
        if not self.flat_start <= x1:
            raise self._out_of_range("flat_start", self.flat_start, f"in [0, {x1:g}] m")
        if not self.amplitude <= self.height_range / 6:
            raise self._out_of_range(
                "amplitude",
                self.amplitude,
                f"in [0, height_range / 6 = {self.height_range / 6:g}] m",
            )
        if not self.correlation_length <= min(self.extent) / 4:
            raise self._out_of_range(
                "correlation_length",
                self.correlation_length,
                f"in (0, min(extent) / 4 = {min(self.extent) / 4:g}] m",
            )
        if not self.cell_size <= self.correlation_length / 4:
            raise self._out_of_range(
                "cell_size",
                self.cell_size,
                f"in [0.0005, correlation_length / 4 = "
                f"{self.correlation_length / 4:g}] m",
            )
        n = [round(e / self.cell_size) + 1 for e in self.extent]
        if n[0] * n[1] > 2_000_000:
            raise self._out_of_range(
                "cell_size", self.cell_size, "coarse enough for <= 2e6 cells"
            )

    def grid(self) -> tuple[np.ndarray, np.ndarray]:
        """x (nx,) and y (ny,) of the height-field vertices [m]."""
        nx, ny = (round(e / self.cell_size) + 1 for e in self.extent)
        x = self.center[0] + np.linspace(-0.5, 0.5, nx) * self.extent[0]
        y = self.center[1] + np.linspace(-0.5, 0.5, ny) * self.extent[1]
        return x, y

    def height_grid(self) -> np.ndarray:
        """Heights (ny, nx) [m]: white noise filtered by FFT to the spectrum
        of C(r), then scaled to RMS = amplitude exactly (before clipping)."""
        x, y = self.grid()
        rng = np.random.default_rng(self.seed)
        noise = rng.standard_normal((len(y), len(x)))
        kx = 2 * np.pi * np.fft.fftfreq(len(x), d=self.cell_size)
        ky = 2 * np.pi * np.fft.fftfreq(len(y), d=self.cell_size)
        k2 = ky[:, None] ** 2 + kx[None, :] ** 2
        # PSD of exp(-r^2/l^2) is ~ exp(-k^2 l^2 / 4): filter by its root
        filt = np.exp(-k2 * self.correlation_length**2 / 8)
        h = np.fft.ifft2(np.fft.fft2(noise) * filt).real
        h -= h.mean()
        rms = h.std()
        if rms > 0:
            h *= self.amplitude / rms
        half = self.height_range / 2
        return np.clip(h, -half, half)

    def boxes(self):
        return []

    def surface_grid(self) -> np.ndarray:
        """height_grid() with the flat start area: what the model holds."""
        h = self.height_grid()
        if self.flat_start > 0:
            x, _ = self.grid()
            u = np.clip((x - self.flat_start) / self.correlation_length, 0, 1)
            h = h * (u * u * (3 - 2 * u))[None, :]
        return h

    def heights(self):
        return self.surface_grid(), self.height_range


@dataclass(kw_only=True)
class HeightMap(Terrain):
    """Heights read from a PNG (grey level in [0, 1]) or a .npy array, times
    height_scale [m per unit], over `extent`; row 0 is at the lowest y. The
    mean height is placed at z = 0. A relative path is relative to base_dir."""

    kind: ClassVar[str] = "heightmap"
    path: str = field("", Text(help=".png (grey level) or .npy heights"))
    height_scale: float = field(
        0.01,
        Limit(float, 0.0, 10.0, lo_open=True, unit="m", help="height per unit"),
    )
    base_dir: str = field("", Text(help="the folder of a relative path"))

    def validate(self) -> None:
        p = self.resolved_path()
        if p.suffix.lower() not in (".png", ".npy") or not p.is_file():
            raise self._out_of_range("path", self.path, "an existing .png or .npy file")
        h = self.height_grid()
        if h.ndim != 2 or min(h.shape) < 2 or not np.isfinite(h).all():
            raise self._out_of_range(
                "path", self.path, "a finite 2-D array, at least 2 x 2"
            )

    def resolved_path(self) -> Path:
        p = Path(self.path)
        return p if p.is_absolute() or not self.base_dir else Path(self.base_dir) / p

    def height_grid(self) -> np.ndarray:
        p = self.resolved_path()
        if p.suffix.lower() == ".npy":
            a = np.load(p).astype(float)
        else:
            import matplotlib.image

            a = matplotlib.image.imread(p).astype(float)
            if a.ndim == 3:
                a = a[..., :3].mean(axis=2)
            a = a[::-1]  # image rows run top-down
        a = a * self.height_scale
        return a - a.mean()

    def metadata(self) -> dict:
        out = super().metadata()
        out.pop("base_dir")
        out["path"] = str(self.resolved_path())
        return out

    def boxes(self):
        return []

    def heights(self):
        h = self.height_grid()
        return h, max(2 * float(np.abs(h).max()), 1e-6)
