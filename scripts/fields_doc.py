"""Write docs/fields.md, the table of every configurable field, from the
field declarations (kind, range, unit, help): `python scripts/fields_doc.py`.
tests/test_config.py checks that the page is what this writes."""

from pathlib import Path

from khr3hv import config

PAGE = Path(__file__).parents[1] / "docs" / "fields.md"
HEAD = """# Every configurable field

Generated from the fields' declarations by `python scripts/fields_doc.py`
(a test fails when this page and the code differ). Each field is declared
once, on its dataclass, with its kind, range, unit and a one-line help; the
same declaration checks a value (`NAME = VALUE is out of range: must be
ALLOWED`), gives `khr3hv run --help` its texts, labels a sweep's axes and
fills this page. A scenario file sets a field as `[section] field = value`
and a sweep as `section.field` (every field here can be swept); the `flat`
terrain kind has only the fields every kind has. Checks across fields (for
example the sensor's natural-frequency and damping limits, docs/sensor.md)
are stated on the pages of their sections.

"""


def text() -> str:
    return HEAD + config.fields_markdown()


if __name__ == "__main__":
    PAGE.write_text(text())
    print(f"wrote {PAGE.name}")
