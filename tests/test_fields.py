"""The field schema: what a Limit allows, its words, and check() on a
dataclass, every message in the one form."""

import dataclasses
import math

import pytest

from khr3hv import fields
from khr3hv.fields import ConfigError, Limit


@pytest.mark.parametrize(
    ("limit", "good", "bad", "words"),
    [
        (
            Limit(float, 0.0, 1.0),
            [0.0, 1, 0.5],
            [-0.1, 1.1, math.nan, "1", True],
            "in [0, 1]",
        ),
        (
            Limit(float, 0.0, 5.0, lo_open=True, hi_open=True, unit="V"),
            [2.5],
            [0.0, 5.0],
            "in (0, 5) V",
        ),
        (
            Limit(float, 0.0, None, unit="m"),
            [0.0, 1e300],
            [-1e-9, math.inf],
            "in [0, inf) m",
        ),
        (
            Limit(float, None, None, unit="m"),
            [-1e9, 1e9],
            [math.inf, math.nan],
            "in (-inf, inf) m",
        ),
        (Limit(float, 0.0, math.pi, unit="rad"), [math.pi], [4.0], "in [0, pi] rad"),
        (Limit(int, 1, 24), [1, 24], [0, 25, 1.0, True], "an integer in [1, 24]"),
        (Limit(int, 0, None), [0, 10**400], [-1, 0.5], "an integer >= 0"),
        (Limit(int, 0, 5, lo_open=True), [1, 5], [0, 6], "an integer in (0, 5]"),
        (Limit(int, None, 5), [-(10**400), 5], [6], "an integer in (-inf, 5]"),
        (Limit(bool), [True, False], [0, 1, "true"], "true or false"),
        (Limit(str, choices=("a", "b")), ["a"], ["c", 1], "one of ['a', 'b']"),
    ],
)
def test_a_limit_allows_its_range_and_says_it(limit, good, bad, words):
    assert limit.words() == words
    assert all(limit.allows(v) for v in good), good
    for v in bad:
        with pytest.raises(ConfigError) as e:
            limit.convert(v, "x")
        assert str(e.value) == f"x = {v!r} is out of range: must be {words}"


def test_check_converts_and_names_the_first_bad_field():
    @dataclasses.dataclass(kw_only=True, frozen=True)
    class C:
        a: float = fields.field(1.0, Limit(float, 0.0, 2.0, unit="s", help="a time"))
        n: int = fields.field(3, Limit(int, 1, 9, help="a count"))

        def __post_init__(self):
            fields.check(self, "C.")

    assert C(a=2).a == 2.0 and isinstance(C(a=2).a, float)
    with pytest.raises(ConfigError, match=r"^C\.n = 0 is out of range: must be"):
        C(a=1.0, n=0)
    assert fields.limit(C, "a").unit == "s"
    assert fields.table(C) == [
        ("a", "float", "1", "in [0, 2] s", "a time"),
        ("n", "int", "3", "an integer in [1, 9]", "a count"),
    ]
