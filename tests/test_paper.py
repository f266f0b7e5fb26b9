"""khr3hv.paper and `khr3hv reproduce`: the per-step events behind Fig. 4,
the 50 % roughness, the figures' files, and the output directory rules
(the whole `reproduce --quick` runs in .ci/run)."""

import math

import numpy as np
import pytest

from khr3hv import episode, paper
from khr3hv.cli import main


@pytest.fixture(scope="module")
def walk():
    cfg = paper.gait_config("smooth-soft", duration=4.0)
    return episode.run(cfg, seeds=[0, 1], trace=True, nthread=2)


def test_steps_are_the_metrics_events(walk):
    m = walk.metrics
    for i, steps in enumerate(walk.steps):
        assert len(steps) == m["steps"][i] > 0
        t = [s[1] for s in steps]
        assert np.mean(np.diff(t)) == pytest.approx(m["mean_step_s"][i], abs=1e-12)
        d = [s[2] for s in steps if math.isfinite(s[2])]
        assert np.mean(d) == pytest.approx(m["mean_transit_delay_s"][i], abs=1e-12)
        assert {s[0] for s in steps} == {0, 1}  # both feet stepped


def test_touchdown_windows_align_on_contact(walk):
    w = paper.touchdown_windows(walk)
    n = len(w["force"])
    assert n >= 4 and w["force"].shape == w["volts"].shape == (n, len(w["t"]))
    before = w["t"] < 0
    # in the air before the touchdown, in contact at it
    assert (w["force"][:, before][:, -1] <= episode.CONTACT_FORCE).all()
    assert (w["force"][:, w["t"] == 0] > episode.CONTACT_FORCE).all()
    # the delay ends at the first sampled V_out above V_REF
    for v, d in zip(w["volts"], w["delays"], strict=True):
        if math.isfinite(d):
            k = np.flatnonzero(np.isclose(w["t"], d))[0]
            assert (
                v[k] > w["v_ref"]
                and (v[~before][: k - before.sum()] <= w["v_ref"]).all()
            )


def test_fig4_and_fig5_draw_from_the_runs(walk, tmp_path):
    runs = {(name, "none"): walk for name in paper.PRESETS}
    stats = paper.fig4(tmp_path / "f4.png", runs)
    s = stats["smooth-soft"]
    assert s["touchdowns"] >= 4 and 0 <= s["tau_n_s"] < 0.5
    assert 0 < s["half_weight_s"] < paper.WINDOW[1] and s["impact_n"] > 1.0
    paper.fig5(tmp_path / "f5.png", runs)
    assert all((tmp_path / f).stat().st_size > 20_000 for f in ("f4.png", "f5.png"))


def test_half_rate():
    amps = [0, 1, 2, 3]
    assert paper.half_rate(amps, [0, 0.2, 0.8, 1]) == pytest.approx(1.5)
    assert paper.half_rate(amps, [0.5, 1, 1, 1]) == 0.0
    assert paper.half_rate(amps, [0, 0, 0.1, 0.4]) == math.inf


def test_firmware_rows_are_what_the_analyzer_reads(walk, tmp_path):
    from khr3hv import hardware

    p = tmp_path / "log.csv"
    p.write_text("\n".join(paper.firmware_rows(walk, sim=1)) + "\n")
    log = hardware.load(p)
    np.testing.assert_array_equal(log.counts, walk.trace["adc_counts"][:, 1])


def test_reproduce_refuses_what_it_would_lose(tmp_path, capsys):
    out = tmp_path / "p"
    out.mkdir()
    (out / "mine.txt").write_text("keep")
    assert main(["reproduce", "--quick", "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["reproduce", "--quick", "--out", str(out), "--force"]) == 2
    assert "not an earlier reproduction" in capsys.readouterr().err
    (out / "report.md").write_text("# old")
    assert main(["reproduce", "--quick", "--out", str(out), "--force"]) == 2
    assert "mine.txt" in capsys.readouterr().err
    assert (out / "mine.txt").read_text() == "keep"
    link = tmp_path / "l"
    link.symlink_to(out)
    assert main(["reproduce", "--quick", "--out", str(link)]) == 2
    assert "symbolic link" in capsys.readouterr().err
    assert main(["reproduce", "--out", str(out / "report.md" / "p")]) == 2
    assert "is a file" in capsys.readouterr().err
    assert main(["reproduce", "--out", "a\0b"]) == 2
    assert "NUL" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["l", "p"]
