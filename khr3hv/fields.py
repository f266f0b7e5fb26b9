"""The field schema and what the config loaders share.

Every configurable field is declared once, on its dataclass, with
`field(default, Limit(...))`: its kind, range, unit and help. `check(obj)`
validates (and converts) an instance's fields with one message format,
`NAME = VALUE is out of range: must be WORDS`; `limits(cls)` and `table(cls)`
give the declarations to the loaders, the command line's help and the docs.
OrNone, TupleOf and Text are the Limits of a field that may be None, of a
tuple of numbers and of any string.

Also here: reading a TOML file with one set of clear errors, and type checks
(a field whose default is a number, or a tuple of numbers, must be given
one, and the error names it), and the near-miss hint that errors naming
an unknown word end with (did_you_mean)."""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """A bad configuration field; the message names it and what it may be."""


def did_you_mean(word: str, choices) -> str:
    """ " (did you mean 'x'?)" for a near miss among choices, else ""."""
    close = difflib.get_close_matches(str(word), [str(c) for c in choices], n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


@dataclass(frozen=True)
class Limit:
    """What a field may hold: its kind (float, int, bool or str); for numbers
    the range from lo to hi (None: unbounded; lo_open / hi_open exclude the
    end), for strings the allowed choices; its unit and a one-line help."""

    kind: type
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""
    help: str = ""
    choices: tuple = ()

    def words(self) -> str:
        """The allowed values in words, e.g. "in (0, 3600] s"."""
        if self.kind is bool:
            return "true or false"
        if self.kind is str:
            return f"one of {list(self.choices)}"
        if self.kind is int and not (self.lo_open or self.hi_open):
            if self.lo is not None and self.hi is None:
                return f"an integer >= {self.lo}"
            if self.lo is not None:
                return f"an integer in [{self.lo}, {self.hi}]"
        left = "(" if self.lo_open or self.lo is None else "["
        right = ")" if self.hi_open or self.hi is None else "]"
        low = "-inf" if self.lo is None else f"{self.lo:g}"
        top = (
            "inf" if self.hi is None else "pi" if self.hi == math.pi else f"{self.hi:g}"
        )
        words = f"in {left}{low}, {top}{right} {self.unit}".rstrip()
        return f"an integer {words}" if self.kind is int else words

    def allows(self, value: Any) -> bool:
        """Whether value is of this kind and in range (no conversion)."""
        try:
            self.convert(value, "")
        except ConfigError:
            return False
        return True

    def convert(self, value: Any, name: str) -> Any:
        """value as this kind, or a ConfigError naming it (`name`)."""
        bad = ConfigError(f"{name} = {value!r} is out of range: must be {self.words()}")
        if self.kind is bool:
            if not isinstance(value, bool):
                raise bad
            return value
        if self.kind is str:
            if value not in self.choices:
                raise bad
            return value
        if self.kind is int and not (
            isinstance(value, numbers.Integral) and not isinstance(value, bool)
        ):
            raise bad
        if not number(value):
            raise bad
        v = int(value) if self.kind is int else float(value)
        lo_ok = self.lo is None or (self.lo < v if self.lo_open else self.lo <= v)
        hi_ok = self.hi is None or (v < self.hi if self.hi_open else v <= self.hi)
        finite = self.kind is int or math.isfinite(v)  # an int may pass 1e308
        if not (finite and lo_ok and hi_ok):
            raise bad
        return v


@dataclass(frozen=True)
class OrNone(Limit):
    """A Limit that also allows None (its help says what None means)."""

    def words(self) -> str:
        return f"{super().words()} or None"

    def convert(self, value: Any, name: str) -> Any:
        return None if value is None else super().convert(value, name)


@dataclass(frozen=True)
class TupleOf(Limit):
    """A tuple with one number per item, each within its Limit; an item's
    help names it in the words ("(sliding in (0, 10], ...)")."""

    kind: type = tuple
    items: tuple[Limit, ...] = ()

    def words(self) -> str:
        # "sliding in (0, 10]", "x > 0 m", but "x: a finite number m"
        parts = []
        for i in self.items:
            w = i.words()
            parts.append(f"{i.help} {w}" if w[:1] in "i<>" else f"{i.help}: {w}")
        return "(" + ", ".join(parts) + ")"

    def convert(self, value: Any, name: str) -> Any:
        bad = out_of_range(name, value, self.words())
        try:
            values = tuple(value)
        except TypeError:
            raise bad from None
        if len(values) != len(self.items):
            raise bad
        try:
            return tuple(
                i.convert(v, name) for i, v in zip(self.items, values, strict=True)
            )
        except ConfigError:
            raise bad from None


@dataclass(frozen=True)
class Text(Limit):
    """Any string: a name or a path that is checked where it is used."""

    kind: type = str

    def words(self) -> str:
        return "a string"

    def convert(self, value: Any, name: str) -> Any:
        if not isinstance(value, str):
            raise out_of_range(name, value, self.words())
        return value


def compact(x: float) -> str:
    """A number as a message shows it: 1e6 for 1e+06, 0.5 for 0.5."""
    return f"{x:g}".replace("e+0", "e").replace("e+", "e")


def out_of_range(name: str, value: Any, words: str) -> ConfigError:
    """The one message format, for the checks a Limit cannot make (one
    field against another): `NAME = VALUE is out of range: must be WORDS`."""
    return ConfigError(f"{name} = {value!r} is out of range: must be {words}")


def field(default: Any = dataclasses.MISSING, limit: Limit | None = None, **kw) -> Any:
    """A dataclass field whose value `check` validates against `limit`."""
    if limit is None:
        raise TypeError("field() needs a Limit")
    meta = {**kw.pop("metadata", {}), "limit": limit}
    return dataclasses.field(default=default, metadata=meta, **kw)


def limits(cls_or_obj: Any) -> dict[str, Limit]:
    """The declared Limit of each field of a dataclass (or instance)."""
    return {
        f.name: f.metadata["limit"]
        for f in dataclasses.fields(cls_or_obj)
        if "limit" in f.metadata
    }


def limit(cls: type, name: str) -> Limit:
    """The Limit of field `name` of dataclass cls."""
    return limits(cls)[name]


def check(obj: Any, prefix: str = "") -> None:
    """Check (and convert, e.g. 1 -> 1.0) every field of dataclass instance
    obj that declares a Limit; the first bad one raises ConfigError naming it
    as prefix + field ("bits", or "EpisodeConfig.duration")."""
    for name, lim in limits(obj).items():
        value = lim.convert(getattr(obj, name), prefix + name)
        if value is not getattr(obj, name):
            object.__setattr__(obj, name, value)


def table(cls: type, only=None) -> list[tuple[str, str, str, str, str]]:
    """(field, kind, default, allowed, help) for each declared field of cls
    (those named in `only`, if given): the rows of a parameter table."""
    rows = []
    for f in dataclasses.fields(cls):
        if only is not None and f.name not in only:
            continue
        lim = f.metadata.get("limit")
        if lim is None:
            continue
        d = f.default if f.default is not dataclasses.MISSING else None
        if isinstance(d, bool):
            shown = str(d).lower()
        elif isinstance(d, float):
            shown = "pi" if d == math.pi else f"{d:.6g}"
        else:
            shown = repr(d)
        rows.append((f.name, lim.kind.__name__, shown, lim.words(), lim.help))
    return rows


def markdown_table(cls: type, only=None) -> str:
    """table(cls, only) as a Markdown table."""
    lines = ["| field | kind | default | allowed | meaning |", "|---|---|---|---|---|"]
    rows = table(cls, only)
    lines += ["| " + " | ".join((f"`{r[0]}`", *r[1:])) + " |" for r in rows]
    return "\n".join(lines)


def number(v: Any) -> bool:
    """A real number, not a bool."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def kind_of(v: Any) -> str:
    """How a message names a TOML value's type: "a string", "a boolean"."""
    names = {str: "a string", bool: "a boolean", list: "a list", dict: "a table"}
    return names.get(type(v), f"a {type(v).__name__}")


def check_numbers(cls: type, values: dict, where: str = "") -> None:
    """Raise ValueError naming the first field of dataclass `cls` in `values`
    that should be a number (or a list of numbers) and is not."""
    for f in dataclasses.fields(cls):
        if f.name not in values:
            continue
        v = values[f.name]
        d = f.default if f.default is not dataclasses.MISSING else None
        numeric = number(d) or (
            d is None and any(t in str(f.type) for t in ("float", "int"))
        )
        if numeric and not (number(v) or (d is None and v is None)):
            raise ValueError(
                f"{where}{f.name} = {v!r} is out of range: must be a number, "
                f"got {kind_of(v)}"
            )
        if isinstance(d, tuple) and d and all(number(x) for x in d):
            if not (isinstance(v, list | tuple) and all(number(x) for x in v)):
                raise ValueError(
                    f"{where}{f.name} = {v!r} is out of range: must be a list of "
                    f"{len(d)} numbers"
                )


BOM = b"\xef\xbb\xbf"  # UTF-8 byte-order mark, as Windows editors write it


def load_toml(f) -> dict:
    """tomllib.load of a binary file, a leading UTF-8 byte-order mark
    allowed (TOML itself forbids it; Notepad writes it)."""
    data = f.read()
    return tomllib.loads(data.removeprefix(BOM).decode("utf-8"))


def read_toml(path: str | Path, label: str, kind: str, error: type) -> dict:
    """The tables of a TOML file; `error` (an exception class) with a one-line
    message for a directory, a missing or unreadable file, a Rerun recording,
    malformed TOML or non-UTF-8 text. `label` names the file in messages
    ("scenario file"), `kind` says what it should be ("a scenario file")."""
    path = Path(path)
    if path.is_dir():
        raise error(f"{label} {str(path)!r} is a directory: pass {kind} (.toml)")
    if not path.is_file():
        raise error(f"{label} {str(path)!r} does not exist")
    try:
        with open(path, "rb") as f:
            if f.read(3) == b"RRF":
                raise error(
                    f"{str(path)!r} is a Rerun recording, not {kind}: "
                    "read it with `khr3hv inspect FILE`"
                )
            f.seek(0)
            return load_toml(f)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{path.name}: malformed TOML: {e}") from None
    except RecursionError:  # tomllib recurses once per nesting level
        raise error(f"{path.name}: malformed TOML: nested too deeply") from None
    except UnicodeDecodeError as e:
        raise error(
            f"{path.name}: not UTF-8 text (byte {e.start}); a TOML file must be UTF-8"
        ) from None
    except OSError as e:
        raise error(f"{label} {str(path)!r}: {e.strerror}") from None


def preset_file(spec: str, base_dir: str | Path = "") -> Path | None:
    """The file a preset spec names (a .toml path, relative to base_dir),
    or None for a preset name."""
    if not spec.endswith(".toml"):
        return None
    p = Path(spec)
    return p if p.is_absolute() or not base_dir else Path(base_dir) / p
