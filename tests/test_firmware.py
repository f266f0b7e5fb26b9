"""The analyzer sketch builds for an Uno where Debian's Arduino toolchain
(arduino-mk, arduino-core-avr, gcc-avr) is installed."""

import shutil
import subprocess
from pathlib import Path

import pytest

SKETCH = Path(__file__).parents[1] / "firmware" / "analyzer"
ARDUINO_MK = Path("/usr/share/arduino/Arduino.mk")


@pytest.mark.skipif(
    not (ARDUINO_MK.exists() and shutil.which("avr-gcc") and shutil.which("make")),
    reason="needs Debian's arduino-mk, arduino-core-avr and gcc-avr",
)
def test_sketch_builds_for_uno(tmp_path):
    work = tmp_path / "analyzer"
    shutil.copytree(SKETCH, work)
    run = subprocess.run(
        ["make", "-s", "-C", str(work)], capture_output=True, text=True
    )
    assert run.returncode == 0, run.stderr[-2000:]
    hexes = list((work / "build-uno").glob("*.hex"))
    assert len(hexes) == 1
    size = (
        subprocess.run(
            ["avr-size", str(next((work / "build-uno").glob("*.elf")))],
            capture_output=True,
            text=True,
            check=True,
        )
        .stdout.split("\n")[1]
        .split()
    )
    text, data = int(size[0]), int(size[1])
    assert text + data < 32256  # the Uno's flash less its bootloader
