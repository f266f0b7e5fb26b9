"""Type checks shared by the config loaders: a field whose default is a
number (or a tuple of numbers) must be given one, and the error names it."""

from __future__ import annotations

import dataclasses
import numbers
from typing import Any


def _number(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def check_numbers(cls: type, values: dict, where: str = "") -> None:
    """Raise ValueError naming the first field of dataclass `cls` in `values`
    that should be a number (or a list of numbers) and is not."""
    for f in dataclasses.fields(cls):
        if f.name not in values:
            continue
        v = values[f.name]
        d = f.default if f.default is not dataclasses.MISSING else None
        numeric = _number(d) or (
            d is None and any(t in str(f.type) for t in ("float", "int"))
        )
        if numeric and not (_number(v) or (d is None and v is None)):
            raise ValueError(
                f"{where}{f.name} = {v!r} is out of range: must be a number"
            )
        if isinstance(d, tuple) and d and all(_number(x) for x in d):
            if not (isinstance(v, list | tuple) and all(_number(x) for x in v)):
                raise ValueError(
                    f"{where}{f.name} = {v!r} is out of range: must be a list of "
                    f"{len(d)} numbers"
                )
