"""A run's Rerun recording: written by `log` (the tick arrays, with the
model's static `geometry` and the viewer's `layout`), read back by `read`
(`khr3hv inspect`, the analyzer), at the entity paths of `entities`.

Rerun is imported only by the functions that write or read a recording.
scenario and background import `log` itself, not the package: `read`
builds its summary with khr3hv.scenario, and the package would close a cycle.
"""

from khr3hv.recording.geometry import geoms_by_body
from khr3hv.recording.layout import blueprint
from khr3hv.recording.log import ContactForces, RerunLog, open_stream
from khr3hv.recording.read import RecordingError, read_frame, summarize

__all__ = [
    "ContactForces",
    "RecordingError",
    "RerunLog",
    "blueprint",
    "geoms_by_body",
    "open_stream",
    "read_frame",
    "summarize",
]
