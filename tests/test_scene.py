"""Scene synthesis: layers, sides, long falls, wind, species, determinism, and bad scene files."""

import numpy as np
import pytest

from leafusd import scene
from leafusd.errors import InputError
from leafusd.exchange import jsonio, scenefile

SAMPLES = jsonio.SCHEMA_DIR.parent / "samples"


@pytest.fixture(scope="module")
def patterns() -> dict:
    return jsonio.read(SAMPLES / "patterns" / "maple.json", "leafusd.patterns")


@pytest.fixture(scope="module")
def samples() -> dict:
    return jsonio.read(SAMPLES / "features" / "maple_small.json", "leafusd.features")


def tracks(patterns, **overrides):
    scene_file = overrides.pop("scene", None)
    cfg = scenefile.load_scene(scene_file, **{k: overrides.pop(k) for k in list(overrides)
                                              if k in ("leaves", "layers", "fps", "duration", "seed")})
    for k, v in overrides.items():
        setattr(cfg, k, v)
    return cfg, scene.build_tracks(patterns, cfg)


def airborne(t):
    return t.visible & (np.linalg.norm(t.velocity, axis=2) > 0)


def test_shapes_units_and_metadata(patterns):
    cfg, t = tracks(patterns, leaves=40, duration=4.0, fps=24)
    assert t.position.shape == (40, 96, 3) and t.orientation.shape == (40, 96, 4)
    np.testing.assert_allclose(np.linalg.norm(t.orientation, axis=2), 1.0, atol=1e-12)
    assert t.ids[0] == "leaf_0000" and t.ids[-1] == "leaf_0039"
    assert all(len(p) >= 1 and all(i.startswith("pattern_") for i in p) for p in t.patterns)
    np.testing.assert_allclose(t.times[:3], [0, 1 / 24, 2 / 24])
    # metres: a falling leaf moves a few tenths of a metre to a couple of metres per second
    speed = np.linalg.norm(t.velocity, axis=2)[airborne(t)]
    assert 0.1 < np.median(speed) < 3.0
    # the card is the samples' object size in metres
    assert t.card[0, 0] == pytest.approx(patterns["rest_size"][0] * patterns["pixel_size"])
    assert np.all(t.position[..., 2] < 0)  # in front of the camera, which looks along -Z


def test_deeper_layers_are_slower_and_smaller_in_proportion(patterns):
    _, t = tracks(patterns, leaves=400, duration=6.0)
    speed = np.linalg.norm(t.velocity[..., :2], axis=2)
    fly = airborne(t)
    per_speed, per_size = [], []
    for k in range(5):
        m = (t.layer == k)[:, None] & fly
        per_speed.append(speed[m].mean() / t.coefficients[k])
        per_size.append(t.scale[..., 2][m].mean() / t.coefficients[k])
    assert np.all(np.diff(t.coefficients) < 0)  # deeper: smaller coefficient
    assert np.ptp(per_speed) / np.mean(per_speed) < 0.15  # speed / c_k the same on every layer
    np.testing.assert_allclose(per_size, 1.0)


def test_front_and_back_swap_exactly_where_dx_changes_sign(patterns):
    _, t = tracks(patterns, leaves=60, duration=5.0)
    for i in range(60):
        s = np.sign(t.swing[i])
        live = np.flatnonzero(t.visible[i] & (s != 0))
        for a, b in zip(live[:-1], live[1:], strict=True):
            if b == a + 1:
                assert (t.front[i, a] != t.front[i, b]) == (s[a] != s[b])


def test_every_leaf_reaches_the_ground_and_rests(patterns):
    _, t = tracks(patterns, leaves=80, duration=90.0, fps=10, appear_window=0.2)
    assert np.all(t.land >= 0)
    for i in range(80):
        after = t.position[i, t.land[i]:]
        assert np.allclose(after[:, 1], 0.0) and np.allclose(after, after[0])
        assert t.visible[i, t.land[i]:].all()


def test_landing_remove_hides_the_leaf(patterns):
    cfg, t = tracks(patterns, leaves=30, duration=60.0, fps=10, landing="remove")
    for i in np.flatnonzero(t.land >= 0):
        assert not t.visible[i, t.land[i]:].any() and t.visible[i, t.land[i] - 1]


def test_chained_joins_do_not_jump(patterns, samples):
    ps = scene.prepare_patterns(patterns)
    rng = np.random.default_rng(0)
    order, pieces = scene.chain(ps, rng.integers(0, len(ps.segments), 40), 30, rng)
    tau = np.tile(np.arange(600, dtype=float), (40, 1))
    values, _ = scene.sample_chains(ps, pieces, tau)
    ends = np.cumsum(ps.atlas.length[pieces], axis=1)
    piece = np.stack([np.searchsorted(ends[i], tau[i], side="right") for i in range(40)])
    at_join = (piece[:, 1:] % 2 == 1) | (piece[:, :-1] % 2 == 1)  # odd pieces are the cross-fades
    steps = np.abs(np.diff(values, axis=1))
    sample_steps = np.max([np.abs(np.diff(np.c_[s["theta"], s["dx"], s["dy"]], axis=0)).max(axis=0)
                           for s in samples["sequences"]], axis=0)
    pattern_theta = max(np.abs(np.diff(seg[:, 0])).max() for seg in ps.segments)
    assert steps[..., 3][at_join].max() <= sample_steps[1]  # dx
    assert steps[..., 4][at_join].max() <= sample_steps[2]  # dy
    assert steps[..., 0][at_join].max() <= max(sample_steps[0], pattern_theta)  # angle


def test_wind_shifts_the_mean_motion_by_its_amount(patterns):
    _, calm = tracks(patterns, leaves=50, duration=3.0, at_start=1.0, ground=-100.0)
    _, windy = tracks(patterns, leaves=50, duration=3.0, at_start=1.0, ground=-100.0, wind=(0.7, 0.2))
    dv = windy.velocity - calm.velocity
    fly = airborne(calm) & airborne(windy)
    np.testing.assert_allclose(dv[..., 0][fly], (0.7 * calm.coefficient[:, None] * np.ones_like(dv[..., 0]))[fly])
    np.testing.assert_allclose(dv[..., 1][fly], (0.2 * calm.coefficient[:, None] * np.ones_like(dv[..., 1]))[fly])
    drift = windy.position[:, -1, 0] - calm.position[:, -1, 0]
    np.testing.assert_allclose(drift, 0.7 * calm.coefficient * (calm.frames - 1) / calm.fps, rtol=1e-9)


def test_gusts_come_and_go(patterns):
    cfg = scene.SceneConfig(gusts=2, gust_velocity=(2.0, 0.0), gust_duration=1.0, duration=10.0)
    w = scene.wind_field(cfg, np.arange(300) / 30.0, np.random.default_rng(1))
    assert w[:, 0].max() == pytest.approx(2.0, abs=0.05) or w[:, 0].max() > 2.0
    assert w[:, 0].min() == 0.0


def test_petals_fall_at_their_coefficient(patterns):
    cfg = scenefile.load_scene(SAMPLES / "scenes" / "cherry_blossom.toml")
    cfg.wind, cfg.gusts, cfg.ground, cfg.leaves = (0.0, 0.0), 0, -100.0, 200
    petals = scene.build_tracks(patterns, cfg)
    cfg.species[0].speed = 1.0
    leaves = scene.build_tracks(patterns, cfg)
    fly = airborne(petals)
    ratio = petals.velocity[..., 1][fly] / leaves.velocity[..., 1][fly]
    np.testing.assert_allclose(ratio[np.abs(leaves.velocity[..., 1][fly]) > 1e-9], 0.6)


def test_tilt_mode_turns_over_without_jumps(patterns):
    _, flat = tracks(patterns, leaves=40, duration=5.0)
    _, t = tracks(patterns, leaves=40, duration=5.0, mode="tilt")
    # tilt = the rotation left after undoing theta about the view axis (the same draws in both modes)
    qz = flat.orientation * np.array([1, -1, -1, -1])  # conjugate of the sprite-mode rotation
    qx = scene.quat_mul(qz, t.orientation)
    np.testing.assert_allclose(qx[..., 2:], 0.0, atol=1e-12)  # only a rotation about the card's long axis
    tilt = np.degrees(2 * np.arctan2(qx[..., 1], qx[..., 0]))
    lean = np.degrees(np.arccos(np.clip(flat.scale[..., 1] / flat.coefficient[:, None], 0, 1)))
    live = t.visible[:, 1:] & t.visible[:, :-1]
    turn = np.abs(np.diff(tilt, axis=1))[live]
    assert turn.max() <= np.abs(np.diff(lean, axis=1))[live].max() + 180.0 / scene.FLIP_FRAMES + 1e-6
    assert tilt.max() > 90.0  # it turns over: the back faces the camera at times
    normal_z = 1 - 2 * (t.orientation[..., 1] ** 2 + t.orientation[..., 2] ** 2)  # > 0: front faces the camera
    np.testing.assert_array_equal(t.front, normal_z >= 0)
    np.testing.assert_allclose(t.scale[..., 1], np.broadcast_to(t.coefficient[:, None], t.scale.shape[:2]))


def test_same_scene_and_seed_same_tracks_other_seed_other(patterns):
    _, a = tracks(patterns, scene=SAMPLES / "scenes" / "autumn_street.toml")
    _, b = tracks(patterns, scene=SAMPLES / "scenes" / "autumn_street.toml")
    _, c = tracks(patterns, scene=SAMPLES / "scenes" / "autumn_street.toml", seed=8)
    for k in ("position", "orientation", "scale", "visible", "front"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    assert not np.array_equal(a.position, c.position)


def test_sample_scenes_load(patterns):
    for name in ("autumn_street", "cherry_blossom"):
        cfg = scenefile.load_scene(SAMPLES / "scenes" / f"{name}.toml")
        assert cfg.name == name and cfg.background.is_file() and cfg.species
        t = scene.build_tracks(patterns, cfg)
        assert t.visible.any()


def test_command_line_overrides_win(patterns):
    cfg = scenefile.load_scene(SAMPLES / "scenes" / "autumn_street.toml", leaves=12, layers=3, fps=24,
                               duration=2.0, seed=99)
    assert (cfg.leaves, len(cfg.depths), cfg.fps, cfg.duration, cfg.seed) == (12, 3, 24, 2.0, 99)


# ------------------------------------------------------------------------------------------- bad scenes
@pytest.mark.parametrize("text, message", [
    ('leafs = 3', "unknown key 'leafs'"),
    ('[wind]\nspeed = 3', "unknown key 'wind.speed'"),
    ('leaves = "many"', "leaves: 'many' is not of type 'integer'"),
    ('leaves = -4', "leaves: -4 is less than the minimum of 1"),
    ('fps = -30', "fps: -30 is less than or equal to the minimum of 0"),
    ('[[species]]\nname = "x"\nsprite = "nope.png"', "species[0].sprite: no such file 'nope.png'"),
    ('[layers]\ncount = 3\ncoefficients = [1.0, 0.5, 0.0]', "layers.coefficients[2]: 0.0 is less than or equal"),
    ('[layers]\ncount = 3\ncoefficients = [1.0, 0.5]', "layers.coefficients has 2 values for 3 layers"),
    ('duration = 86400', "duration: 86400 is greater than the maximum of 3600"),
    ('mode = "3d"', "mode: '3d' is not one of ['sprite', 'tilt']"),
    ('leaves = [', "not a valid TOML file"),
])
def test_bad_scene_files_name_the_key(tmp_path, text, message):
    f = tmp_path / "bad.toml"
    f.write_text(text + "\n")
    with pytest.raises(InputError) as e:
        scenefile.load_scene(f)
    assert message in str(e.value) and "bad.toml" in str(e.value)


def test_sprite_that_is_not_an_image(tmp_path):
    (tmp_path / "leaf.png").write_text("not a png")
    (tmp_path / "s.toml").write_text('[[species]]\nname = "x"\nsprite = "leaf.png"\n')
    with pytest.raises(InputError, match="species\\[0\\]: .*leaf.png: not an image"):
        scenefile.load_scene(tmp_path / "s.toml")


def test_patterns_that_do_not_fall_cannot_fill_a_shot(patterns):
    upward = {**patterns, "patterns": [{**p, "dy": [-abs(v) - 0.1 for v in p["dy"]]} for p in patterns["patterns"]]}
    with pytest.raises(InputError, match="duration: these patterns do not fall"):
        scene.build_tracks(upward, scenefile.load_scene(None))


def test_plot_draws_a_scenes_tracks(tmp_path):
    import cv2

    from .conftest import run_cli

    png = tmp_path / "tracks.png"
    r = run_cli("plot", str(SAMPLES / "scenes" / "cherry_blossom.toml"), "-o", str(png))
    assert r.returncode == 0, r.stderr
    img = cv2.imread(str(png))
    assert img is not None and img.shape[1] >= 900 and img.std() > 10
    bare = tmp_path / "bare.toml"
    bare.write_text("leaves = 5\n")
    r = run_cli("plot", str(bare), "-o", str(tmp_path / "x.png"))
    assert r.returncode == 2 and "names no patterns file; pass --patterns" in r.stderr


def test_image_plane_projection_of_the_frame_corners():
    from leafusd.plot import image_plane

    cfg = scene.SceneConfig()
    half_w, half_h = scene.frame_extent(cfg, np.array([5.0]))

    class T:
        camera = {"position": [0.0, cfg.camera_height, 0.0], "fov": cfg.fov, "aspect": cfg.aspect}
        position = np.array([[[half_w[0], cfg.camera_height + half_h[0], -5.0]]])

    np.testing.assert_allclose(image_plane(T)[0, 0], [cfg.aspect, 1.0])


def test_species_names_must_be_safe_and_unique(tmp_path):
    sprite = SAMPLES / "sprites" / "maple_00.png"
    (tmp_path / "a.toml").write_text(f'[[species]]\nname = "2-maple"\nsprite = "{sprite}"\n')
    with pytest.raises(InputError, match=r"species\[0\]\.name: '2-maple' does not match"):
        scenefile.load_scene(tmp_path / "a.toml")
    (tmp_path / "b.toml").write_text(f'[[species]]\nname = "m"\nsprite = "{sprite}"\n' * 2)
    with pytest.raises(InputError, match="species names must differ"):
        scenefile.load_scene(tmp_path / "b.toml")


def test_a_negative_seed_is_refused(tmp_path):
    (tmp_path / "s.toml").write_text("seed = -1\n")
    with pytest.raises(InputError, match="seed: -1 is less than the minimum of 0"):
        scenefile.load_scene(tmp_path / "s.toml")


def test_tilt_turn_overs_complete_even_at_the_start(patterns):
    _, flat = tracks(patterns, leaves=60, duration=3.0)
    _, t = tracks(patterns, leaves=60, duration=3.0, mode="tilt")
    qx = scene.quat_mul(flat.orientation * np.array([1, -1, -1, -1]), t.orientation)
    tilt = 2 * np.arctan2(qx[..., 1], qx[..., 0])
    lean = np.arccos(np.clip(flat.scale[..., 1] / flat.coefficient[:, None], 0, 1))
    target = np.where(flat.front, lean, np.pi - lean)  # the side each frame shows, squarely
    flips = np.zeros(flat.front.shape, dtype=bool)
    flips[:, 1:] = flat.front[:, 1:] != flat.front[:, :-1]
    recent = np.zeros_like(flips)
    for k in range(scene.FLIP_FRAMES):  # a turn-over is still under way for FLIP_FRAMES frames
        recent[:, k:] |= flips[:, : flips.shape[1] - k]
    settled = t.visible & ~recent
    assert settled.sum() > 1000
    np.testing.assert_allclose(np.angle(np.exp(1j * (tilt - target)))[settled], 0.0, atol=1e-9)


def test_bleed_gives_transparent_texels_the_nearest_leaf_colour():
    from leafusd import sprites
    from leafusd.exchange import image

    rgba = image.read_rgba(SAMPLES / "sprites" / "maple_03.png")
    out = sprites.bleed(rgba)
    solid = rgba[..., 3] >= 128
    assert np.array_equal(out[..., 3], rgba[..., 3]) and np.array_equal(out[solid], rgba[solid])
    leaf_colours = {tuple(c) for c in rgba[solid][:, :3]}
    assert all(tuple(c) in leaf_colours for c in out[~solid][::97, :3])
    # next to the cut-out's edge a transparent texel takes the colour of a leaf texel beside it
    ys, xs = np.nonzero(~solid[1:-1, 1:-1] & solid[1:-1, 2:])
    for y, x in zip(ys[:50] + 1, xs[:50] + 1, strict=True):
        beside = [tuple(rgba[y + dy, x + dx, :3]) for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0))
                  if solid[y + dy, x + dx]]
        assert tuple(out[y, x, :3]) in beside


def test_the_scene_does_not_load_the_learning_stage():
    # scene builds tracks from patterns: it needs their columns, not the SOM (nor numba's start-up)
    import subprocess
    import sys

    code = "import sys, leafusd.scene; print('numba' in sys.modules, 'leafusd.learn' in sys.modules)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["False", "False"]
