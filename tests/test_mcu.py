"""The MCU's ADC: quantisation, noise and its per-episode seeds."""

import numpy as np
import pytest

from khr3hv.mcu import MCU, ADCConfig


def test_adc_quantisation():
    mcu = MCU(ADCConfig(), nsim=2)
    lsb = 5.0 / 1024
    v = np.array([[0.0, 0.75], [4.999, 7.0]])
    counts, volts = mcu.read(v)
    assert counts.tolist() == [[0, int(0.75 / lsb)], [1023, 1023]]
    np.testing.assert_allclose(volts, counts * lsb)
    assert np.all(np.abs(volts[:, :1] - v[:, :1]) < lsb)
    c8 = MCU(ADCConfig(bits=8), nsim=1).read(np.array([[1.0, 0.0]]))[0]
    assert c8[0, 0] == int(1.0 / (5.0 / 256))


def test_adc_noise_and_seed():
    cfg = ADCConfig(noise=0.01)
    v = np.full((3, 2), 0.7)
    a = MCU(cfg, nsim=3, seed=[1, 2, 3])
    b = MCU(cfg, nsim=3, seed=[1, 2, 3])
    ra = np.array([a.read(v)[1] for _ in range(2000)])
    rb = np.array([b.read(v)[1] for _ in range(2000)])
    np.testing.assert_array_equal(ra, rb)  # same seeds, same samples
    assert not np.array_equal(ra[:, 0], ra[:, 1])  # seeds differ per sim
    assert ra.std() == pytest.approx(0.01, rel=0.1)
    assert ra.mean() == pytest.approx(0.7 - 5 / 1024 / 2, abs=1e-3)
    # one sim's noise does not depend on the batch it runs in
    c = MCU(cfg, nsim=1, seed=2)
    rc = np.array([c.read(v[:1])[1] for _ in range(2000)])
    np.testing.assert_array_equal(rc[:, 0], ra[:, 1])
    # no noise: exact quantisation, seed irrelevant
    q = MCU(ADCConfig(), nsim=3, seed=5).read(v)[1]
    np.testing.assert_array_equal(q, MCU(ADCConfig(), nsim=3, seed=9).read(v)[1])
