"""Generated inputs to the CLI (scenario TOML fields, run options, analyzer
and volts CSV rows and banners, fit tables): each case ends with exit 0 and
finite results, or exit 2 and a one-line error naming what was wrong; never
a traceback. Each case's work is bounded by its input (episodes of at most
0.1 s, tables of a few dozen rows), not by a clock."""

import contextlib
import io
import json
import math
import tempfile
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from khr3hv.cli import main

pytestmark = pytest.mark.slow

FUZZ = settings(
    max_examples=12,
    deadline=None,
    derandomize=True,  # the same cases on every run: no flaky CI
    database=None,  # nothing written into the checkout
    suppress_health_check=[HealthCheck.too_slow],
)


def call(argv: list[str]) -> tuple[int, str]:
    """(exit code, stderr) of main(argv) in this process; no RuntimeWarning
    (numpy's overflow or invalid value: a non-finite result)."""
    out, err = io.StringIO(), io.StringIO()
    with (
        contextlib.redirect_stdout(out),
        contextlib.redirect_stderr(err),
        warnings.catch_warnings(record=True) as caught,
    ):
        warnings.simplefilter("always", RuntimeWarning)
        try:
            rc = main(argv)
        except SystemExit as e:  # argparse's errors
            rc = e.code
        numeric = [w for w in caught if issubclass(w.category, RuntimeWarning)]
        assert not numeric, (argv, [str(w.message) for w in numeric])
    return rc, err.getvalue()


def check(argv: list[str], names) -> str | None:
    """Run argv: exit 0 (return None) or exit 2 with an error naming one of
    names (return its message)."""
    rc, err = call(argv)
    assert "Traceback" not in err, err
    assert rc in (0, 2), (argv, rc, err)
    if rc == 0:
        return None
    line = err.strip().splitlines()[-1]
    assert " error: " in line, err
    assert any(str(n) in line for n in names), (argv, names, line)
    return line


def finite(x, allow_nan: bool = False) -> bool:
    """Every number in a JSON value is finite (NaN allowed: "none measured")."""
    if isinstance(x, dict):
        return all(finite(v, allow_nan) for v in x.values())
    if isinstance(x, list):
        return all(finite(v, allow_nan) for v in x)
    if isinstance(x, float):
        return math.isfinite(x) or (allow_nan and math.isnan(x))
    return True


# -- values -----------------------------------------------------------------

NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.sampled_from([0, -0.0, 1e-320, 5e-324, 1e308, -1, 0.05, 0.5, 1.5]),
)
TEXT = st.text(
    st.characters(blacklist_categories=("Cs",), blacklist_characters="\0"),
    max_size=8,
)
OPTION_TEXT = st.one_of(
    NUMBERS.map(repr), TEXT, st.sampled_from(["nan", "-inf", "1e-320", "", "0x10"])
)
TOML_VALUES = st.one_of(
    NUMBERS,
    st.booleans(),
    TEXT,
    st.lists(st.integers(-3, 3), max_size=2),
    st.just({"x": 1}),
)


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v) if abs(v) < 2**63 else f'"{v}"'
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        # TOML wants control characters, '"' and '\\' escaped, nothing else
        return (
            '"'
            + "".join(f"\\u{ord(c):04x}" if c < " " or c in '"\\\x7f' else c for c in v)
            + '"'
        )
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"


# short episodes only: a valid duration the fuzzer finds must not run long
DURATIONS = st.one_of(
    st.sampled_from(["0.05", "0.1", "0.0495", "0", "-0.05", "nan", "inf", "1e-320"]),
    st.sampled_from(["3600.5", "1e400", "abc", "", "0.05s"]),
)
FIELDS = {
    "run": ["seed", "perturb_xy", "perturb_yaw", "vary_terrain_seed", "duration"],
    "controller": ["name", "v_ref", "kp", "nonsense"],
    "sensor": ["preset", "pads", "ms"],
    "adc": ["bits", "full_scale", "period", "noise"],
    "terrain": ["preset", "stiffness", "damping", "friction"],
}


@st.composite
def scenario(draw):
    """(TOML text, the field changed) on the default scenario."""
    section = draw(st.sampled_from([*FIELDS, "name", "top"]))
    if section == "name":
        v = draw(TOML_VALUES)
        return f"name = {toml_value(v)}\n", "name"
    if section == "top":
        key = draw(st.sampled_from(["run", "adc", "grid", "colour"]))
        return f"{key} = {toml_value(draw(TOML_VALUES))}\n", key
    key = draw(st.sampled_from(FIELDS[section]))
    v = draw(TOML_VALUES)
    if section == "run" and key == "duration":
        v = draw(st.sampled_from([0.05, 0.0495, 0, -1, math.nan, 3601, True, "x"]))
    head = f"[{section}]\n"
    if section == "terrain" and key != "preset":
        head += 'preset = "smooth-soft"\n'
    return f"{head}{key} = {toml_value(v)}\n", key


# -- run --------------------------------------------------------------------


def _check_run_output(out: Path) -> None:
    s = json.loads((out / "summary.json").read_text())
    assert finite(s), s


@FUZZ
@given(
    duration=DURATIONS,
    seed=st.one_of(st.none(), OPTION_TEXT, st.integers(-5, 2**64).map(str)),
    v_ref=st.one_of(st.none(), OPTION_TEXT),
)
def test_run_options(duration, seed, v_ref):
    argv = ["run", "--no-rerun", "--no-plots", "--quiet", f"--duration={duration}"]
    names = ["--duration"]
    if seed is not None:
        argv.append(f"--seed={seed}")
        names.append("--seed")
    if v_ref is not None:
        argv.append(f"--v-ref={v_ref}")
        names.append("--v-ref")
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "run"
        if check([*argv, "--out", str(out)], names) is None:
            _check_run_output(out)


@settings(FUZZ, max_examples=40)  # most end at validation, in ms
@given(case=scenario())
def test_run_scenario_fields(case):
    text, field = case
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "s.toml"
        path.write_text(text, encoding="utf-8")
        out = Path(d) / "run"
        argv = ["run", str(path), "--no-rerun", "--no-plots", "--quiet"]
        # the TOML's own duration is checked, then this one runs
        argv += ["--duration", "0.05", "--out", str(out)]
        # an unknown terrain preset is reported as "terrain = ..."
        names = [field, "terrain ="] if field == "preset" else [field]
        if check(argv, names) is None:
            _check_run_output(out)


# -- analyze ----------------------------------------------------------------

BANNER = {
    "rate_hz": "100",
    "adc_bits": "10",
    "adc_ref_v": "5.0",
    "supply_v": "5.0",
    "rm_ohm": "100000",
}
BAD_NUMBERS = st.sampled_from(
    ["0", "-1", "", "abc", "nan", "inf", "1e400", "1e-320", "25", "2.5", "1e9"]
)
ROW_NUMBERS = st.one_of(
    st.integers(-2, 2**33), st.floats(allow_nan=True, allow_infinity=True)
)


@st.composite
def analyzer_csv(draw):
    """(CSV text, what an error may name): mostly a valid log, at times with
    a bad banner value, header or row."""
    volts = draw(st.booleans())
    banner = dict(BANNER)
    if draw(st.integers(0, 2)) == 0:
        banner[draw(st.sampled_from(list(BANNER)))] = draw(BAD_NUMBERS)
    header = "t_s,v_l,v_r" if volts else "t_us,adc_l,adc_r"
    lines = [
        "# khr3hv-analyzer 1 " + " ".join(f"{k}={v}" for k, v in banner.items()),
        header if draw(st.integers(0, 9)) else draw(st.sampled_from(["t,a,b", ""])),
    ]
    t0 = draw(st.sampled_from([0, 4294900000]))  # 0 or just before the wrap
    for i in range(draw(st.integers(0, 60))):
        # a stance/swing pattern: both feet loaded, then one at a time
        phase = (i // 8) % 4
        a, b = (900 if phase != 1 else 20), (900 if phase != 3 else 20)
        t = (t0 + i * 10000) % 2**32
        if volts:
            t, a, b = i * 0.01, a * 5.0 / 1023, b * 5.0 / 1023
        if draw(st.integers(0, 14)) == 0:  # a stray value
            j = draw(st.integers(0, 2))
            t, a, b = [
                draw(ROW_NUMBERS) if k == j else x for k, x in enumerate((t, a, b))
            ]
        lines.append(f"{t},{a},{b}")
    names = [*BANNER, *header.split(","), "row", "line", "sample", "header", "data"]
    return "\n".join(lines) + "\n", names


@FUZZ
@given(
    case=analyzer_csv(),
    v_ref=st.one_of(st.none(), OPTION_TEXT),
    v_contact=st.one_of(st.none(), OPTION_TEXT),
)
def test_analyze_csv(case, v_ref, v_contact):
    text, names = case
    options = {"--v-ref": (v_ref, "v_ref"), "--v-contact": (v_contact, "v_contact")}
    s = _json_of("analyze", "log.csv", text, names, options)
    assert s is None or finite(s, allow_nan=True), s


def _json_of(cmd: str, name: str, text: str, names: list, options: dict):
    """`khr3hv CMD FILE --json OUT` and the options given (flag -> (value or
    None: left out, what else an error may name than the flag)) on text
    written to FILE; what it wrote to OUT, or None where it refused."""
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / name
        path.write_text(text, encoding="utf-8")
        argv = [cmd, str(path), "--json", str(Path(d) / "out.json")]
        for flag, (v, *also) in options.items():
            if v is not None:
                argv.append(f"{flag}={v}")
                names = [*names, flag, *also]
        if check(argv, names) is None:
            return json.loads((Path(d) / "out.json").read_text())
    return None


# -- fit --------------------------------------------------------------------


@st.composite
def fit_csv(draw):
    """(CSV text, what an error may name): mostly a valid table or series."""
    dynamic = draw(st.booleans())
    header = "t_s,force_n,v_out" if dynamic else "force_n,v_out"
    lines = [header if draw(st.integers(0, 9)) else draw(st.sampled_from(["f,v", ""]))]
    for i in range(draw(st.integers(0, 12))):
        f = draw(st.floats(0.5, 30))
        row = [i * 1e-3, f, 0.5 + f / 10] if dynamic else [f, 0.5 + f / 10]
        if draw(st.integers(0, 9)) == 0:
            row[draw(st.integers(0, len(row) - 1))] = draw(ROW_NUMBERS)
        lines.append(",".join(map(str, row)))
    names = [*header.split(","), "line", "row", "points", "is out of range"]
    return "\n".join(lines) + "\n", names


@FUZZ
@given(case=fit_csv(), free=st.one_of(st.none(), st.sampled_from(["r0", "x", ""])))
def test_fit_csv(case, free):
    text, names = case
    s = _json_of("fit", "data.csv", text, names, {"--free": (free,)})
    assert s is None or finite(s["values"]), s


# -- inputs the generated cases found, now named in their errors -------------


@pytest.mark.parametrize(
    "text,field",
    [
        ('[adc]\nnoise = "x"\n', "noise"),
        ("[adc]\nperiod = [1]\n", "period"),
        ('[terrain]\npreset = "smooth-soft"\ndamping = "-"\n', "damping"),
        ("[terrain]\npreset = 0.0\n", "preset"),
        ("[sensor]\npreset = { x = 1 }\n", "preset"),  # TypeError: unhashable
        ("[adc]\nperiod = 1e308\n", "period"),  # OverflowError in round()
        ("[adc]\nperiod = 1e-320\n", "period"),  # OverflowError in round()
    ],
)
def test_found_inputs_name_their_field(text, field):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "s.toml"
        path.write_text(text, encoding="utf-8")
        argv = ["run", str(path), "--no-rerun", "--no-plots", "--quiet"]
        check([*argv, "--duration", "0.05", "--out", str(Path(d) / "run")], [field])


def test_analyze_volts_beyond_the_adc_refused():
    # 1e308 V: was accepted and printed as inf with an overflow warning
    log = Path(__file__).parent / "fixtures" / "analyzer_stream.csv"
    rc, err = call(["analyze", str(log), "--v-ref=1e308", "--v-contact=1e307"])
    assert rc == 2 and "--v-ref" in err, err
