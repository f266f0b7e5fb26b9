"""ticks.Recorder buffers and the Rerun geometry: shapes, values against the
episode's own trace, geoms per body, height-field mesh."""

import numpy as np
import pytest

from khr3hv import episode, recording, robot, scene, terrains, ticks
from khr3hv.recording import geometry


@pytest.fixture(scope="module")
def traced():
    cfg = episode.EpisodeConfig(duration=0.5)
    rec = ticks.Recorder(adc_lsb=cfg.adc.lsb)
    r = episode.run(cfg, trace=True, on_tick=rec)
    rec.finish()
    return r, rec


def test_recorder_matches_trace(traced):
    r, rec = traced
    a = rec.arrays()
    n = 50
    assert a["time"].shape == (n,)
    for k in ("f_press", "z", "V_out", "adc", "foot_x", "foot_z"):
        assert a[k].shape == (n, 2), k
    assert a["xpos"].shape[0] == n and a["xquat"].shape[2] == 4
    tr = {k: v[:, 0] for k, v in r.trace.items() if k != "time"}
    np.testing.assert_array_equal(a["time"], r.trace["time"])
    np.testing.assert_array_equal(a["f_press"], tr["f_press"])
    np.testing.assert_array_equal(a["V_out"], tr["v_out"])
    np.testing.assert_array_equal(a["foot_z"], tr["foot_z"])
    np.testing.assert_array_equal(a["torso_pos"], tr["torso_pos"])
    np.testing.assert_array_equal(a["torso_zaxis"], tr["torso_zaxis"])
    np.testing.assert_array_equal(a["phase"], tr["ctl_phase"])
    np.testing.assert_allclose(a["adc"], tr["adc_counts"] * 5.0 / 1024)
    # sensor deflection: >= 0 (an unloaded film settles onto zero from
    # either side: -4e-178 m seen), larger under more force
    assert (a["z"] >= -1e-15).all() and a["z"].max() > 1e-7
    assert rec.final_torso_pos.shape == (3,)
    assert rec.end_time() == pytest.approx(0.5)


def test_geoms_by_body_robot():
    import rerun as rr

    m = scene.build_model(terrain=terrains.get("smooth-hard"))
    g = recording.geoms_by_body(m)
    torso = m.body("torso").id
    assert torso in g
    kinds = {type(a) for items in g.values() for _, a in items}
    assert rr.Boxes3D in kinds  # the visual geoms are boxes
    # the soles (sprung on compliant ground) are bodies with boxes
    assert m.body("left_sole").id in g
    nvis = sum(
        1 for i in range(m.ngeom) if m.geom_group[i] != 3 and m.geom_rgba[i][3] > 0
    )
    logged = 0
    for items in g.values():
        for _, a in items:
            for field in ("half_sizes", "lengths"):
                col = getattr(a, field, None)
                if col is not None:
                    logged += len(col.as_arrow_array())
                    break
    assert logged == nvis


def test_hfield_mesh():
    m = scene.build_model(terrain=terrains.get("non-smooth-soft"))
    assert m.nhfield == 1
    v, tri = geometry._hfield_mesh(m, 0)
    nrow, ncol = int(m.hfield_nrow[0]), int(m.hfield_ncol[0])
    assert v.shape == (nrow * ncol, 3)
    assert tri.shape == (2 * (nrow - 1) * (ncol - 1), 3)
    assert tri.min() == 0 and tri.max() == nrow * ncol - 1
    rx, ry, top, _ = m.hfield_size[0]
    assert np.allclose(np.abs(v[:, :2]).max(0), [rx, ry])
    assert 0 <= v[:, 2].min() and v[:, 2].max() <= top + 1e-12


def test_blueprint_builds():
    import rerun.blueprint as rrb

    assert isinstance(recording.blueprint(), rrb.Blueprint)


def test_geom_types_capsule_sphere_cylinder():
    import mujoco
    import rerun as rr

    spec = mujoco.MjSpec()
    b = spec.worldbody.add_body(name="b", pos=[0, 0, 1])
    G = mujoco.mjtGeom
    b.add_geom(type=G.mjGEOM_CAPSULE, size=[0.01, 0.05, 0], pos=[0.1, 0, 0])
    b.add_geom(type=G.mjGEOM_SPHERE, size=[0.02, 0, 0])
    b.add_geom(type=G.mjGEOM_CYLINDER, size=[0.03, 0.04, 0])
    b.add_geom(type=G.mjGEOM_CAPSULE, size=[0.01, 0.05, 0], group=3)  # collision
    spec.worldbody.add_geom(type=G.mjGEOM_PLANE, size=[0, 0, 1])
    m = spec.compile()
    g = recording.geoms_by_body(m)
    items = dict(g[1])
    assert set(items) == {"capsules", "spheres", "cylinders"}
    cap = items["capsules"]
    assert isinstance(cap, rr.Capsules3D)
    # centred MuJoCo capsule -> rerun capsule starting at one cap: z - half
    start = cap.translations.as_arrow_array().to_pylist()[0]
    assert np.allclose(start, [0.1, 0, -0.05])
    assert np.allclose(cap.lengths.as_arrow_array().to_pylist(), [0.1])
    assert [n for n, _ in g[0]] == ["plane0"]


class _Sink:
    """A RerunLog stand-in that keeps what it is sent."""

    def __init__(self):
        self.ticks = []

    def static(self, model):
        self.forces = recording.ContactForces(model)

    def send(self, a):
        pass

    def final(self, t, pos):
        pass

    def contacts(self, times, states):
        self.ticks.extend(self.forces(s) for s in states)


def test_contact_arrows_carry_the_robots_weight():
    cfg = episode.EpisodeConfig(duration=0.5)
    sink = _Sink()
    rec = ticks.Recorder(adc_lsb=cfg.adc.lsb, log=sink)
    episode.run(cfg, on_tick=rec)
    rec.finish()
    assert len(sink.ticks) == 50
    pos, force = sink.ticks[20]  # 0.2 s: standing still, before the first shift
    assert pos.shape == force.shape and pos.shape[0] >= 4
    weight = robot.MASS * 9.81
    assert force[:, 2].sum() == pytest.approx(weight, rel=0.02)
    assert np.abs(force[:, :2].sum(0)).max() < 0.02 * weight
    # the ground pushes up on the soles, which sit near z = 0
    assert (force[:, 2] >= 0).all() and np.abs(pos[:, 2]).max() < 0.005


@pytest.fixture(scope="module")
def short_rrd(tmp_path_factory):
    from khr3hv.cli import main

    out = tmp_path_factory.mktemp("bp") / "run"
    # with the balance layer: its tilt estimate has a view of its own
    argv = ["run", "--duration", "0.5", "--balance", "imu", "--quiet", "--no-plots"]
    argv += ["--out", str(out)]
    assert main(argv) == 0
    return out / "recording.rrd"


def _views(part):
    import rerun.blueprint as rrb

    if isinstance(part, rrb.View):
        yield part
    else:
        for sub in part.contents:
            yield from _views(sub)


# the archetype whose columns each view kind draws
_DRAWS = {"TimeSeries": ":Scalars:scalars", "TextLog": ":TextLog:text", "3D": ":"}


def test_blueprint_queries_match_logged_entities(short_rrd):
    """Every query expression of every view selects logged data of the kind
    the view draws, by Rerun's own entity path filter."""
    import rerun.server

    bp = recording.blueprint()
    views = list(_views(bp.root_container))
    assert len(views) == 9
    srv = rerun.server.Server(host="127.0.0.1", datasets={"runs": [str(short_rrd)]})
    try:
        ds = srv.client().get_dataset("runs")
        matched = {}
        for v in views:
            exprs = [v.contents] if isinstance(v.contents, str) else v.contents
            origin = str(v.origin).strip("/")
            for e in exprs:
                e = e.replace("$origin", origin)
                names = ds.filter_contents([e]).reader(index="sim_time").schema().names
                hits = [n for n in names if _DRAWS[v.class_identifier] in n]
                assert hits, (v.name, e)
                matched[(v.name, e)] = hits
        static = ds.reader(index=None).to_pandas()
    finally:
        srv.shutdown()
    # the two panels that were empty: both feet, as Scalars
    assert matched[("pad force f_press [N]", "feet/left/f_press")] == [
        "/feet/left/f_press:Scalars:scalars"
    ]
    assert matched[("sensor deflection z [m]", "feet/right/z")] == [
        "/feet/right/z:Scalars:scalars"
    ]
    assert {"/world/torso:Transform3D:translation"} <= set(
        matched[("robot", "world/**")]
    )

    def first(name):
        return static[name].dropna().iloc[0].tolist()

    # V_out and the ADC trace of one foot are told apart by colour; units in
    # the legend names and the view titles
    for s in robot.SIDES:
        cv = first(f"/feet/{s}/V_out:SeriesLines:colors")
        ca = first(f"/feet/{s}/adc:SeriesLines:colors")
        assert cv != ca
        assert first(f"/feet/{s}/adc:SeriesLines:names") == [f"{s} ADC [V]"]
        assert first(f"/feet/{s}/f_press:SeriesLines:names") == [f"{s} f_press [N]"]
    for v in views[2:]:
        assert str(v.name).endswith("]"), v.name


def test_blueprint_camera_and_panels():
    import rerun.blueprint as rrb

    bp = recording.blueprint()
    assert not bp.collapse_panels
    for p in (bp.blueprint_panel, bp.selection_panel, bp.time_panel):
        assert p.state == rrb.PanelState.Expanded
    (view3d,) = [v for v in _views(bp.root_container) if v.class_identifier == "3D"]
    eye = view3d.properties["EyeControls3D"]
    pos = np.array(eye.position.as_arrow_array().to_pylist()[0])
    target = np.array(eye.look_target.as_arrow_array().to_pylist()[0])
    # about 1 m off, from the side and a little above the 0.36 m tall robot
    dist = np.linalg.norm(pos - target)
    assert 0.6 < dist < 1.2
    assert 0.1 < target[2] < 0.3 and abs(target[1]) < 0.05
    assert abs(pos[1] - target[1]) > abs(pos[0] - target[0])  # side-on
    assert 0 < pos[2] - target[2] < 0.5 * dist  # not steeply down
