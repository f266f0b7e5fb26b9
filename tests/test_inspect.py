"""`khr3hv inspect`: the summary rebuilt from the recording alone matches
summary.json of the same run."""

import json
import socket

import numpy as np
import pytest
from _common import EPISODE_METRICS

from khr3hv.cli import main


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("insp") / "run"
    # 3.5 s: a completed step and a transit delay on smooth-soft
    argv = [
        "run",
        "--duration",
        "3.5",
        "--terrain",
        "smooth-soft",
        "--quiet",
        "--no-plots",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    return out


KEYS = (*EPISODE_METRICS, "peak_force_n")


def test_round_trip_matches_summary(run_dir):
    from khr3hv.recording import summarize

    s, a, scenario = summarize(run_dir / "recording.rrd")
    ref = json.loads((run_dir / "summary.json").read_text())
    assert s["steps"] >= 1
    for k in KEYS:
        assert s[k] == ref[k], k  # the same float64 values: exact
    assert scenario == ref["scenario"]
    assert s["ticks"] == 350 and a["f_press"].shape == (350, 2)
    assert len(s["step_durations_s"]) == max(0, s["steps"] - 1)


def test_cli_inspect_json_and_plots(run_dir, tmp_path, capsys):
    rec = str(run_dir / "recording.rrd")
    assert main(["inspect", rec, "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    ref = json.loads((run_dir / "summary.json").read_text())
    assert {k: s[k] for k in KEYS} == {k: ref[k] for k in KEYS}
    pdir = tmp_path / "plots"
    assert main(["inspect", rec, "--plots", str(pdir)]) == 0
    assert sorted(p.name for p in pdir.iterdir()) == ["feet.png", "legs_x.png"]
    assert "steps" in capsys.readouterr().out
    # plots already there: refused without --force
    assert main(["inspect", rec, "--plots", str(pdir)]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["inspect", rec, "--plots", str(pdir), "--force"]) == 0


def test_text_table_is_aligned(run_dir, capsys):
    assert main(["inspect", str(run_dir / "recording.rrd")]) == 0
    rows = capsys.readouterr().out.splitlines()[1:]
    labels = [r[2:].split("  ")[0] for r in rows]
    assert labels[-1] == "step durations" and "fell" in labels
    # every value starts in the same column
    starts = {len(r) - len(r[2:].split("  ", 1)[1].lstrip()) for r in rows}
    assert len(starts) == 1, rows


def test_bad_recording(tmp_path, capsys):
    assert main(["inspect", str(tmp_path / "none.rrd")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_server_listens_on_loopback_only(run_dir):
    """The reader's server binds 127.0.0.1 only (no network beyond loopback)."""
    from pathlib import Path

    import rerun.server

    srv = rerun.server.Server(
        host="127.0.0.1", datasets={"runs": [str(run_dir / "recording.rrd")]}
    )
    try:
        url = srv.url()
        assert "127.0.0.1" in url
        port = int(url.rstrip("/").rsplit(":", 1)[1])
        socket.create_connection(("127.0.0.1", port)).close()  # it listens
        tcp = Path("/proc/net/tcp")
        if tcp.exists():
            listen = [
                line.split()[1]
                for line in tcp.read_text().splitlines()[1:]
                if line.split()[3] == "0A" and line.split()[1].endswith(f":{port:04X}")
            ]
            assert listen and all(a.startswith("0100007F") for a in listen), listen
    finally:
        srv.shutdown()


def test_recording_holds_scene_and_series(run_dir):
    """Static geometry once, per-tick body transforms, arrows, events."""
    import rerun.server

    srv = rerun.server.Server(
        host="127.0.0.1", datasets={"runs": [str(run_dir / "recording.rrd")]}
    )
    try:
        ds = srv.client().get_dataset("runs")
        names = set(ds.reader(index="sim_time").schema().names)
        static = ds.reader(index=None).to_pandas()
    finally:
        srv.shutdown()
    for n in (
        "/world/torso:Transform3D:translation",
        "/world/left_foot:Transform3D:quaternion",
        "/world/left_sole:Transform3D:translation",
        "/world/pad_force:Arrows3D:vectors",
        "/world/contacts:Arrows3D:vectors",
        "/controller/events:TextLog:text",
        "/legs/x/left:Scalars:scalars",
        "/feet/right/adc:Scalars:scalars",
        "/feet/v_ref:Scalars:scalars",
    ):
        assert n in names, n
    assert "/world/torso/boxes:Boxes3D:half_sizes" in static.columns
    assert "/world/torso:Transform3D:translation" not in static.columns


def test_round_trip_of_a_fall(tmp_path):
    """Lifting a foot with almost no weight shift topples the robot: fall
    time, steps and distance at the fall come back from the recording too."""
    from khr3hv.recording import summarize

    toml = tmp_path / "fall.toml"
    toml.write_text(
        '[controller]\nname = "open-loop"\nshift_roll = 0.01\ncom_target = -0.05\n'
        "lift_height = 0.04\n"
        "[run]\nduration = 3.0\n"
    )
    out = tmp_path / "run"
    assert main(["run", str(toml), "--quiet", "--no-plots", "--out", str(out)]) == 0
    ref = json.loads((out / "summary.json").read_text())
    assert ref["fell"] is True and 0 < ref["fall_time_s"] < 3.0
    s, _, _ = summarize(out / "recording.rrd")
    for k in KEYS:
        assert s[k] == ref[k], k


def _bad_files(rec, tmp_path):
    good = rec.read_bytes()
    n = len(good)
    crc = bytearray(good)
    for i in range(int(n * 0.97), int(n * 0.97) + 16):
        crc[i] ^= 0x5A
    files = {
        "empty.rrd": b"",
        "random.rrd": bytes(np.random.default_rng(1).integers(0, 256, 5000, np.uint8)),
        "crc.rrd": bytes(crc),
        "header_only.rrd": good[:100],
        # a run killed part way: a prefix of its recording
        "partial_2.rrd": good[: n // 50],
        "partial_30.rrd": good[: n * 3 // 10],
        "partial_60.rrd": good[: n * 6 // 10],
        "text.rrd": b"time,force\n0,1\n",
        "scenario.toml": b"[run]\nduration = 1.0\n",
    }
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    return [tmp_path / name for name in files]


def test_unreadable_recordings_exit_2_with_one_line(run_dir, tmp_path, capfd):
    for path in [*_bad_files(run_dir / "recording.rrd", tmp_path), tmp_path]:
        assert main(["inspect", str(path)]) == 2, path.name
        err = capfd.readouterr().err.strip()
        assert err.startswith("khr3hv inspect: error: "), err
        assert "\n" not in err and "Traceback" not in err, err
        assert path.name in err
    # the reasons, for the kinds that have a distinct one
    main(["inspect", str(tmp_path / "empty.rrd")])
    assert "is empty" in capfd.readouterr().err
    main(["inspect", str(tmp_path / "scenario.toml")])
    assert "khr3hv run FILE" in capfd.readouterr().err
    main(["inspect", str(tmp_path / "text.rrd")])
    assert "not a Rerun recording" in capfd.readouterr().err
    main(["inspect", str(tmp_path / "crc.rrd")])
    assert "cannot be read" in capfd.readouterr().err


def test_plots_dir_that_cannot_be_written_refused(run_dir, tmp_path, capfd):
    rec = str(run_dir / "recording.rrd")
    (tmp_path / "afile").write_text("mine")
    for bad, needle in (
        (tmp_path / "afile", "is a file, not a directory"),
        (tmp_path / "afile" / "plots", "is a file, not a directory"),
        (tmp_path / "a\0b", "NUL byte"),
    ):
        assert main(["inspect", rec, "--plots", str(bad)]) == 2
        err = capfd.readouterr().err.strip()
        assert err.startswith("khr3hv inspect: error: --plots") and needle in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]
    assert (tmp_path / "afile").read_text() == "mine"


def test_mistyped_option_names_the_command(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["inspect", str(tmp_path / "r.rrd"), "--jsn"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == (
        "khr3hv inspect: error: unrecognized arguments: --jsn (did you mean '--json'?)"
    )
