"""The hardware side: the two-channel pressure-sensor analyzer (Arduino,
firmware/analyzer) and the sensor model's calibration.

- serial: record the analyzer's serial stream into a new CSV;
- logs: the stream format, and voltage logs from a CSV, a simulation trace
  (.npz) or a recording (.rrd);
- analysis: each foot's events in a log, by khr3hv.events (the rules the
  simulation's metrics use), measured as the simulation summary is;
- plots: the analyzer's figure (the paper's Fig. 6f);
- fit: fit the sensor model to measured data, read/write sensor presets.

The analyzer's API is importable from here; the fit from hardware.fit.
"""

from khr3hv.hardware import fit
from khr3hv.hardware.analysis import (
    ADC_MARGIN,
    ALWAYS_IN_CONTACT,
    PLATEAU,
    SIDES,
    SWING_V,
    Analysis,
    FootEvents,
    analyze,
    check_contact_threshold,
    contact_threshold,
    default_v_ref,
    detect_foot,
    foot_events,
)
from khr3hv.hardware.logs import (
    ADC_BITS,
    ADC_REF_V,
    BANNER,
    BANNER_LIMITS,
    HEADER,
    VOLTS_COLUMNS,
    WRAP_GAP_S,
    Log,
    check_banner,
    counts_to_volts,
    load,
    load_csv,
    load_npz,
    load_rrd,
    parse_banner,
    parse_row,
    save_trace,
)
from khr3hv.hardware.plots import plot
from khr3hv.hardware.serial import (
    DEFAULT_BAUD,
    LogWriter,
    RecordStats,
    count_rows,
    record,
    record_stream,
)

__all__ = [
    "ADC_BITS",
    "ADC_MARGIN",
    "ADC_REF_V",
    "ALWAYS_IN_CONTACT",
    "BANNER",
    "BANNER_LIMITS",
    "DEFAULT_BAUD",
    "HEADER",
    "PLATEAU",
    "SIDES",
    "SWING_V",
    "VOLTS_COLUMNS",
    "WRAP_GAP_S",
    "Analysis",
    "FootEvents",
    "Log",
    "LogWriter",
    "RecordStats",
    "analyze",
    "check_banner",
    "check_contact_threshold",
    "contact_threshold",
    "count_rows",
    "counts_to_volts",
    "default_v_ref",
    "detect_foot",
    "fit",
    "foot_events",
    "load",
    "load_csv",
    "load_npz",
    "load_rrd",
    "parse_banner",
    "parse_row",
    "plot",
    "record",
    "record_stream",
    "save_trace",
]
