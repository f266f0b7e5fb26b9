"""Terrain generators: sinkage calibration, roughness statistics, errors."""

import math

import mujoco
import numpy as np
import pytest

from khr3hv import terrains as T

G = 9.81


def block_scene(terrain, mass=1.4, half=(0.025, 0.02, 0.01), xy=(0.1, 0.045)):
    """A free block whose box sits in a jointless child body (its sole), as
    the robot's feet: a compliant ground springs that body."""
    spec = mujoco.MjSpec()
    spec.option.timestep = 1e-3
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    body = spec.worldbody.add_body(name="block", pos=[*xy, half[2] + 1e-4])
    body.add_freejoint()
    body.explicitinertial = True
    body.mass = mass
    body.ipos = [0, 0, 0]
    body.inertia = [mass * 1e-4] * 3
    sole = body.add_body(name="block_sole")
    sole.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=list(half), density=0)
    terrain.add_to(spec, feet=["block_sole"] if terrain.compliant else [])
    return spec.compile()


def rest(model, seconds=1.5):
    data = mujoco.MjData(model)
    for _ in range(round(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
    assert not data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
    return data


def sinkage(terrain, mass, half=(0.025, 0.02, 0.01)):
    data = rest(block_scene(terrain, mass, half))
    return half[2] - data.body("block").xpos[2]


@pytest.mark.parametrize("k", [5e3, 1.4e4, 1e5])
@pytest.mark.parametrize("mass", [0.7, 1.4])
@pytest.mark.parametrize("half", [(0.025, 0.02, 0.01), (0.015, 0.015, 0.02)])
def test_static_sinkage_matches_kg(k, mass, half):
    b = {5e3: 500.0, 1.4e4: 1000.0, 1e5: 750.0}[k]
    sink = sinkage(T.Flat(stiffness=k, damping=b, plate_mass=0.5), mass, half)
    predicted = mass * G / k  # any footprint on one plate
    assert sink == pytest.approx(predicted, rel=0.10)


@pytest.mark.parametrize("name", ["smooth-hard", "smooth-soft"])
def test_presets_sinkage(name):
    t = T.preset(name)
    assert sinkage(t, 1.4) == pytest.approx(1.4 * G / t.stiffness, rel=0.10)


def test_rigid_ground_barely_sinks():
    assert abs(sinkage(T.Flat(), 1.4)) < 5e-6


def test_contact_solref_alone_is_not_a_spring():
    # Evidence for the plates: with a direct solref the sinkage of a free block
    # does not depend on its mass, so no solref value is an N/m.
    spec_sinks = []
    for mass in (0.7, 1.4):
        spec = mujoco.MjSpec()
        spec.option.timestep = 1e-3
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        g = spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 1])
        g.priority, g.solref = 1, [-1e3, -63]
        g.solimp = [0.5, 0.5, 0.001, 0.5, 2]
        body = spec.worldbody.add_body(name="block", pos=[0, 0, 0.01])
        body.add_freejoint()
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.025, 0.02, 0.01], mass=mass
        )
        data = rest(spec.compile())
        spec_sinks.append(0.01 - data.body("block").xpos[2])
    assert spec_sinks[0] == pytest.approx(spec_sinks[1], rel=0.02)


@pytest.mark.parametrize("name", T.names())
def test_every_preset_is_stable(name):
    data = rest(block_scene(T.preset(name), xy=(0.0, 0.045)), seconds=0.5)
    assert np.isfinite(data.qpos).all()


def correlation_length(h, dx):
    """Lag where the circular autocorrelation falls to 1/e, both axes."""
    h = h - h.mean()
    acf = np.fft.ifft2(np.abs(np.fft.fft2(h)) ** 2).real
    acf /= acf[0, 0]
    out = []
    for line in (acf[0, : h.shape[1] // 2], acf[: h.shape[0] // 2, 0]):
        i = np.argmax(line < math.exp(-1))
        a, b = line[i - 1], line[i]
        out.append((i - 1 + (a - math.exp(-1)) / (a - b)) * dx)
    return np.mean(out)


@pytest.mark.parametrize(
    "amp,ell", [(0.002, 0.03), (0.001, 0.02), (0.004, 0.06), (0.003, 0.1)]
)
def test_rough_statistics(amp, ell):
    t = T.Rough(
        amplitude=amp,
        correlation_length=ell,
        cell_size=ell / 6,
        height_range=8 * amp,
        extent=(1.6, 1.2),
        seed=3,
    )
    h = t.height_grid()
    assert h.std() == pytest.approx(amp, rel=0.10)
    assert correlation_length(h, t.cell_size) == pytest.approx(ell, rel=0.10)


def test_rough_height_field_in_model_matches_grid():
    t = T.Rough(seed=2)
    m = block_scene(t)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    x, y = t.grid()
    h = t.surface_grid()
    assert np.array_equal(h[:, -5:], t.height_grid()[:, -5:])
    i, j = len(y) // 2 + 10, len(x) // 3
    geomid = np.zeros(1, np.int32)
    top = np.array([x[j], y[i], 0.5])
    block = m.body("block_sole").id
    dist = mujoco.mj_ray(m, d, top, np.array([0, 0, -1.0]), None, 1, block, geomid)
    assert 0.5 - dist == pytest.approx(h[i, j], abs=1e-5)


def test_seeds():
    a = T.Rough(seed=1).height_grid()
    assert np.array_equal(a, T.Rough(seed=1).height_grid())
    assert not np.allclose(a, T.Rough(seed=2).height_grid())
    o1 = T.Obstacles(seed=1).boxes()
    assert all(
        np.array_equal(p[0], q[0])
        for p, q in zip(o1, T.Obstacles(seed=1).boxes(), strict=True)
    )
    assert not all(
        np.array_equal(p[0], q[0])
        for p, q in zip(o1, T.Obstacles(seed=2).boxes(), strict=True)
    )


def surface_z(model, x, y):
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    geomid = np.zeros(1, np.int32)
    dist = mujoco.mj_ray(
        model,
        d,
        np.array([x, y, 1.0]),
        np.array([0, 0, -1.0]),
        None,
        1,
        model.body("block").id,
        geomid,
    )
    return 1.0 - dist


@pytest.mark.parametrize("height", [0.01, -0.015, 0.03])
def test_steps_have_requested_height(height):
    t = T.Steps(height=height, run=0.1, count=3, start_x=0.15)
    m = block_scene(t, xy=(-0.2, 0.045))
    for y in (0.045, -0.045):
        assert surface_z(m, 0.1, y) == pytest.approx(0.0, abs=1e-9)
        for i in range(3):
            z = surface_z(m, 0.15 + (i + 0.5) * 0.1, y)
            assert z == pytest.approx((i + 1) * height, abs=1e-9)


def test_slope_and_obstacles_geometry():
    t = T.Slope(angle=0.1, start_x=0.15)
    m = block_scene(t, xy=(-0.2, 0.045))
    assert surface_z(m, 0.45, 0.045) == pytest.approx(0.3 * math.tan(0.1), abs=1e-6)
    o = T.Obstacles(count=10, seed=4, stiffness=1e5, damping=750.0, plate_mass=0.5)
    tops = [c[2] + h[2] for c, h, _ in o.boxes()[1:]]
    assert len(tops) == 10 and min(tops) >= 0.002 and max(tops) <= 0.008


def test_heightmap_npy_and_png(tmp_path):
    import matplotlib.image

    a = np.zeros((20, 30))
    a[:, 15:] = 1.0
    np.save(tmp_path / "h.npy", a)
    matplotlib.image.imsave(tmp_path / "h.png", a, cmap="gray", vmin=0, vmax=1)
    for name in ("h.npy", "h.png"):
        t = T.HeightMap(
            path=name,
            base_dir=str(tmp_path),
            height_scale=0.01,
            extent=(0.6, 0.4),
            center=(0.3, 0.0),
        )
        h = t.height_grid()
        assert h.shape == (20, 30)
        assert np.ptp(h) == pytest.approx(0.01, rel=0.01)
        m = block_scene(t, xy=(0.0, 0.1))
        z0, z1 = surface_z(m, 0.05, 0.1), surface_z(m, 0.55, 0.1)
        assert z1 - z0 == pytest.approx(0.01, rel=0.02)


@pytest.mark.parametrize(
    "make,field,allowed",
    [
        (lambda: T.Flat(stiffness=-1.0), "stiffness", "[10, 1e+06]"),
        (lambda: T.Flat(stiffness=1e5, damping=-3.0), "damping", "[0, 10000]"),
        (lambda: T.Flat(stiffness=1e5, plate_mass=0.01), "plate_mass", ">="),
        (lambda: T.Flat(friction=(0, 0, 0)), "friction", "sliding"),
        (lambda: T.Rough(correlation_length=0.0), "correlation_length", "(0, inf)"),
        (lambda: T.Rough(amplitude=0.01), "amplitude", "height_range / 6"),
        (lambda: T.Rough(amplitude=-0.001), "amplitude", "[0, inf)"),
        (lambda: T.Rough(cell_size=0.02), "cell_size", "correlation_length / 4"),
        (lambda: T.Steps(height=0.0), "height", "[-0.1, 0.1]"),
        (lambda: T.Steps(count=50), "start_x", "inside"),
        (lambda: T.Obstacles(size=(0.05, 0.01)), "size", "min <= max"),
        (lambda: T.Slope(angle=1.0), "angle", "[-0.5, 0.5]"),
        (lambda: T.HeightMap(path="missing.npy"), "path", ".png or .npy"),
        (lambda: T.Flat(extent=(0, 1)), "extent", "(0, inf)"),
        (lambda: T.preset("no-such-ground"), "preset", "smooth-hard"),
    ],
)
def test_bad_values_name_field_and_range(make, field, allowed):
    with pytest.raises(ValueError) as e:
        make()
    assert field in str(e.value) and allowed in str(e.value)


def built_in_kinds() -> list[type]:
    """The package's own kinds (a plugin test may have registered more)."""
    return [c for c in T.KINDS.values() if c.__module__.startswith("khr3hv.")]


def test_every_terrain_field_declares_its_limit():
    import dataclasses

    from khr3hv import fields

    for cls in built_in_kinds():
        declared = fields.limits(cls)
        assert [f.name for f in dataclasses.fields(cls)] == list(declared), cls
        assert all(lim.help for lim in declared.values()), cls
    # one message format, naming Class.field
    with pytest.raises(fields.ConfigError, match=r"^Steps\.count = 0 is out of range"):
        T.Steps(count=0)


def test_toml(tmp_path):
    import pathlib

    ex = pathlib.Path(__file__).parents[1] / "examples" / "terrains"
    t = T.get(str(ex / "soft-gravel.toml"))
    assert isinstance(t, T.Rough) and t.seed == 7 and t.friction == (0.8, 0.005, 0.0001)
    s = T.load_toml(ex / "stiffer-smooth-soft.toml")
    assert isinstance(s, T.Flat) and s.stiffness == 1.4e4 and s.plate_mass == 0.5
    assert T.get("smooth-soft") == T.preset("smooth-soft")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('kind = "rough"\namplitude = = 3\n', "malformed TOML"),
        ('kind = "rough"\ncorrelation_length = 0.0\n', "correlation_length"),
        ('kind = "flat"\nstifness = 1e4\n', "stifness.*allowed"),
        ('kind = "lava"\n', "kind"),
    ],
)
def test_a_bad_terrain_file_is_named(tmp_path, text, match):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(ValueError, match=match):
        T.load_toml(bad)


def test_metadata():
    md = T.preset("non-smooth-soft").metadata()
    assert md["kind"] == "rough" and md["seed"] == 1
    assert md["stiffness"] == 5e3 and md["amplitude"] == 0.002
    assert T.from_dict(
        {k: v for k, v in md.items() if k != "effective_plate_mass"}
    ) == T.preset("non-smooth-soft")


def run_single(model, n):
    d = mujoco.MjData(model)
    for _ in range(n):
        mujoco.mj_step(model, d)
    return d.qpos.copy()


def test_batch_builds_each_distinct_ground_once():
    built = []

    def build(t):
        built.append(t)
        return block_scene(t, xy=(0.2, 0.045))

    flat = T.preset("smooth-soft")
    rough = T.Rough(seed=1, stiffness=5e3, damping=500.0, plate_mass=0.5)
    T.make_batch(build, [T.replace(flat, seed=s) for s in range(6)], nthread=1)
    assert len(built) == 1  # a flat ground's seed changes nothing
    built.clear()
    T.make_batch(build, [rough, rough, T.replace(rough, seed=2)], nthread=1)
    # a rough one's does: and this scene's statistic (no <statistic>) follows
    # the ground, so the second seed is no reseeded copy of the first
    assert built == [rough, T.replace(rough, seed=2)]


def test_a_check_on_clipped_heights_reseeds_only_their_like():
    # at amplitude = height_range / 6 most seeds clip at both ends: seeds 2
    # and 3 share their lowest and highest heights, seed 4 its highest only.
    # This scene's statistic follows the ground, so seed 3 passes the check
    # as a copy and says nothing of seed 4, which is built
    built = []

    def build(t):
        built.append(t.seed)
        return block_scene(t, xy=(0.2, 0.045))

    configs = [T.Rough(amplitude=0.02 / 6, seed=s) for s in (2, 3, 4)]
    ends = [(h.min(), h.max()) for h in (t.heights()[0] for t in configs)]
    assert ends[0] == ends[1] and ends[2][0] != ends[0][0] == -0.01
    batch = T.make_batch(build, configs, nthread=1)
    assert built == [2, 3, 4]
    for i, t in enumerate(configs):
        _same_model(batch.get_model(i), block_scene(t, xy=(0.2, 0.045)))


def test_a_batch_on_rough_seeds_builds_two_models_per_ground():
    from khr3hv import scene

    built = []

    def build(t):
        built.append(t)
        return scene.build_model(terrain=t)

    t0 = T.preset("non-smooth-hard")
    other = T.replace(t0, amplitude=0.001)
    configs = [t0, t0, *(T.replace(t0, seed=s) for s in (2, 3)), other]
    configs.append(T.replace(other, seed=4))
    batch = T.make_batch(build, configs, nthread=2)
    # the first of each ground and the one that checks its reseeded copy
    # (built on two threads: in any order); seed 3 is that copy
    assert sorted(map(repr, built)) == sorted(
        map(repr, [t0, other, configs[2], configs[5]])
    )
    for i, t in enumerate(configs):
        _same_model(batch.get_model(i), scene.build_model(terrain=t))


def _same_model(a, b):
    for n in _array_names(a):
        assert getattr(a, n).tobytes() == getattr(b, n).tobytes(), n
    assert a.opt == b.opt and a.stat == b.stat and a.vis == b.vis


def _array_names(model):
    return [n for n in dir(model) if isinstance(getattr(model, n, None), np.ndarray)]


@pytest.mark.parametrize("name", ["non-smooth-hard", "non-smooth-soft", "rough-large"])
def test_a_reseeded_model_is_the_model_built_on_that_seed(name):
    from khr3hv.terrains._base import reseed_model

    from khr3hv import scene

    t0 = T.preset(name)
    m0 = scene.build_model(terrain=t0)
    kept = m0.hfield_data.copy()
    for seed in (2, 7):  # the presets' own seed is 1
        t = T.replace(t0, seed=seed)
        m = reseed_model(m0, t)
        _same_model(m, scene.build_model(terrain=t))
    np.testing.assert_array_equal(m0.hfield_data, kept)  # a copy: the source kept
    # a ground of another kind, or a model without this package's height
    # field: nothing to reseed
    assert reseed_model(m0, T.preset("smooth-hard")) is None
    assert reseed_model(scene.build_model(terrain="smooth-hard"), t0) is None


@pytest.mark.parametrize(
    "configs",
    [
        [  # per-simulation fields
            T.Flat(stiffness=5e3, damping=500.0, plate_mass=0.5),
            T.Flat(stiffness=1e5, damping=750.0, plate_mass=0.5, friction=(0.5, 0, 0)),
            T.Flat(stiffness=2e4, damping=100.0, plate_mass=0.8),
        ],
        [  # per-simulation models: other height fields
            T.Rough(seed=1, stiffness=5e3, damping=500.0, plate_mass=0.5),
            T.Rough(seed=2, stiffness=1e5, damping=750.0, plate_mass=0.5),
        ],
    ],
)
def test_batch_matches_single_simulations(configs):
    def build(t):
        return block_scene(t, xy=(0.2, 0.045))

    batch = T.make_batch(build, configs, nthread=2)
    n = 300
    batch.step(nstep=n)
    for i, t in enumerate(configs):
        np.testing.assert_allclose(batch.qpos[i], run_single(build(t), n), atol=1e-12)


@pytest.mark.parametrize("name", ["smooth-soft", "smooth-hard"])
@pytest.mark.parametrize("y", [-0.06, -0.03, 0.0, 0.03, 0.06])
def test_foot_sinks_the_same_across_the_corridor(name, y):
    """A foot-sized footprint (the robot's 108 x 72 mm sole, 0.7 kg: half
    the robot) sinks m g / k_g wherever it stands, y = 0 included."""
    t = T.preset(name)
    mass, half = 0.7, (0.054, 0.036, 0.008)
    data = rest(block_scene(t, mass, half, xy=(0.1, y)))
    sink = half[2] - data.body("block").xpos[2]
    assert sink == pytest.approx(mass * G / t.stiffness, rel=0.10)


def test_height_fields_meet_the_sole_points_with_sliding_friction():
    """On a height field only the soles' sphere points touch (condim 3);
    flat ground meets the pads with the friction's full condim 6."""
    from khr3hv import robot, scene

    rough = scene.build_model(terrain="non-smooth-hard")
    hf = rough.geom("terrain_hfield")
    assert hf.condim[0] == 3 and hf.conaffinity[0] & robot.POINT_BIT
    assert not hf.conaffinity[0] & robot.PAD_BIT
    npoints = sum(
        1 for g in range(rough.ngeom) if rough.geom_contype[g] == robot.POINT_BIT
    )
    assert npoints == 2 * robot.SOLE_POINTS[0] * robot.SOLE_POINTS[1]
    flat = scene.build_model(terrain="smooth-hard")
    box = flat.geom("terrain_box0")
    assert box.condim[0] == 6 and box.conaffinity[0] & robot.PAD_BIT
    assert not box.conaffinity[0] & robot.POINT_BIT


def test_batch_field_diff_sees_every_models_options():
    """A model in the middle of a batch whose options differ (not an array
    field) makes the batch use set_models, not per-field expansion."""
    from khr3hv.terrains import differing_fields

    from khr3hv import scene

    a, b, c = (scene.build_model() for _ in range(3))
    assert differing_fields([a, b, c]) == set()
    b.opt.timestep = 0.002
    assert differing_fields([a, b, c]) is None


def _own_table(cls, base) -> str:
    """fields.markdown_table(cls) without the fields cls inherits from base."""
    import dataclasses

    from khr3hv import fields

    inherited = {f.name for f in dataclasses.fields(base)}
    lines = fields.markdown_table(cls).splitlines()
    return "\n".join(
        lines[:2] + [r for r in lines[2:] if r.split("`")[1] not in inherited]
    )


def test_docs_field_tables_are_the_declared_ones():
    import pathlib

    from khr3hv import fields

    doc = (pathlib.Path(__file__).parents[1] / "docs" / "terrains.md").read_text()
    assert fields.markdown_table(T.Terrain) in doc
    for cls in built_in_kinds():
        if cls is not T.Flat:
            assert f"\n`{cls.kind}` (" in doc and _own_table(cls, T.Terrain) in doc
