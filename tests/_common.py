"""Names several test files share: the metrics every episode reports, the
shipped example data and the shortest `khr3hv run`."""

from pathlib import Path

ROOT = Path(__file__).parents[1]
EXAMPLE_DATA = ROOT / "examples" / "data"
WALK_CSV = EXAMPLE_DATA / "analyzer_walk_synthetic.csv"

# in EpisodeResult.metrics, summary.json and a recording's summary alike
EPISODE_METRICS = (
    "fell",
    "fall_time_s",
    "steps",
    "distance_m",
    "mean_step_s",
    "mean_transit_delay_s",
)

# 0.1 s, summary.json only: for tests of options and errors, not of walking
QUICK_RUN = ("run", "--duration", "0.1", "--no-rerun", "--no-plots", "--quiet")
