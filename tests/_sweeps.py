"""What the sweep tests share: a small spec, planning and writing one, comparing
tables, the shortest sweep and its one-line errors."""

import math
import textwrap

from khr3hv import sweep

SPEC = """
episodes_per_point = 2
chunk_size = 3
[base]
terrain = "non-smooth-soft"
run.duration = 0.5
run.seed = 5
[grid]
terrain.stiffness = [5e3, 1e5]
controller.v_ref = [0.7, 0.8]
"""


def plan(text: str, tmp_path=None):
    import tomllib

    return sweep.plan(tomllib.loads(textwrap.dedent(text)), base_dir=tmp_path or ".")


def write(tmp_path, text, name="spec.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def same_table(a, b) -> bool:
    """Equal schema and values, NaN equal to NaN (Table.equals says no)."""
    if a.schema != b.schema or a.num_rows != b.num_rows:
        return False
    for c in a.column_names:
        x, y = a[c].to_pylist(), b[c].to_pylist()
        for u, v in zip(x, y, strict=True):
            nan = isinstance(u, float) and math.isnan(u)
            if not (u == v or (nan and isinstance(v, float) and math.isnan(v))):
                return False
    return True


TINY = "[base]\nrun.duration = 0.1\n"


def sweep_error(capsys, *needles):
    err = capsys.readouterr().err.strip()
    assert err.startswith("khr3hv sweep: error: ") and "\n" not in err, err
    for n in needles:
        assert n in err, err
