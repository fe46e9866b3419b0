"""Scene synthesis: layers, sides, long falls, wind, species, determinism, and bad scene files."""

import re
import tomllib
from dataclasses import MISSING, fields

import numpy as np
import pytest

from leafusd import scene
from leafusd.errors import InputError
from leafusd.exchange import scenefile
from leafusd.files import jsonio, schema
from leafusd.scene import chains

SAMPLES = schema.SCHEMA_DIR.parent / "samples"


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


@pytest.mark.parametrize("layer_mode", ["perspective", "flat"])
def test_deeper_layers_are_as_fast_and_large_in_the_world_or_scaled_by_c_when_flat(patterns, layer_mode):
    _, t = tracks(patterns, leaves=400, duration=6.0, layer_mode=layer_mode)
    speed = np.linalg.norm(t.velocity[..., :2], axis=2)
    fly = airborne(t)
    world = t.coefficients if layer_mode == "flat" else np.ones_like(t.coefficients)
    per_speed, per_size = [], []
    for k in range(5):
        m = (t.layer == k)[:, None] & fly
        per_speed.append(speed[m].mean() / world[k])
        per_size.append(t.scale[..., 2][m].mean() / world[k])
    assert np.all(np.diff(t.coefficients) < 0)  # deeper: smaller coefficient
    np.testing.assert_array_equal(t.world_scale, world[t.layer])
    assert np.ptp(per_speed) / np.mean(per_speed) < 0.15  # speed / world scale the same on every layer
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
    np.testing.assert_allclose(dv[..., 0][fly], (0.7 * calm.world_scale[:, None] * np.ones_like(dv[..., 0]))[fly])
    np.testing.assert_allclose(dv[..., 1][fly], (0.2 * calm.world_scale[:, None] * np.ones_like(dv[..., 1]))[fly])
    drift = windy.position[:, -1, 0] - calm.position[:, -1, 0]
    np.testing.assert_allclose(drift, 0.7 * calm.world_scale * (calm.frames - 1) / calm.fps, rtol=1e-9)


@pytest.mark.parametrize("gusts", [1, 3, 8])  # 8 in 10 s: some overlap
def test_gusts_come_and_go_at_their_times(gusts):
    # the model: each gust is a raised-cosine bump of gust_velocity, gust_duration long, centred on a time drawn
    # uniformly over the shot, on top of the constant wind
    cfg = scene.SceneConfig(duration=10.0, wind=(0.3, -0.1), gusts=gusts, gust_velocity=(2.0, 0.5), gust_duration=1.0)
    centres = np.random.default_rng(1).uniform(0.0, cfg.duration, cfg.gusts)  # the draws wind_field makes
    dt = 1e-3
    t = np.arange(-1.0, cfg.duration + 1.0, dt)
    w = scene.wind_field(cfg, t, np.random.default_rng(1))
    wind, gust, half = np.array(cfg.wind), np.array(cfg.gust_velocity), cfg.gust_duration / 2

    u = (t[:, None] - centres[None]) / cfg.gust_duration  # (T, G), a gust lasts while |u| < 1/2
    bumps = np.where(np.abs(u) < 0.5, 0.5 + 0.5 * np.cos(2 * np.pi * u), 0.0).sum(axis=1)
    np.testing.assert_allclose(w, wind + gust * bumps[:, None], rtol=0, atol=1e-12)
    calm = ~(np.abs(u) < 0.5).any(axis=1)
    assert calm.any() and np.array_equal(w[calm], np.broadcast_to(wind, w[calm].shape))  # exactly, between gusts
    # at its centre a gust adds its full velocity (and the tails of any gust it overlaps)
    peak = scene.wind_field(cfg, centres, np.random.default_rng(1))
    others = [sum(0.5 + 0.5 * np.cos(2 * np.pi * (c - d) / cfg.gust_duration) for d in centres
                  if d != c and abs(c - d) < half) for c in centres]
    np.testing.assert_allclose(peak, wind + gust * (1.0 + np.array(others))[:, None], rtol=0, atol=1e-12)

    # timing read off the field alone: it leaves the constant wind within a sample of each gust's start, and is
    # back within a sample of its end (gusts that overlap make one spell)
    gusty = (w != wind).any(axis=1)
    edges = np.flatnonzero(np.diff(gusty.astype(int)))
    starts, ends = t[edges[::2] + 1], t[edges[1::2]]
    spells = []
    for a, b in sorted(zip(centres - half, centres + half, strict=True)):
        if spells and a < spells[-1][1]:
            spells[-1][1] = max(spells[-1][1], b)
        else:
            spells.append([a, b])
    assert len(starts) == len(ends) == len(spells)
    np.testing.assert_allclose(starts, [a for a, _ in spells], rtol=0, atol=dt)
    np.testing.assert_allclose(ends, [b for _, b in spells], rtol=0, atol=dt)
    assert np.all((starts + ends) / 2 >= 0.0) and np.all((starts + ends) / 2 <= cfg.duration)  # within the shot


def test_no_gusts_no_draws():
    # without gusts the field is the constant wind and takes nothing from the generator (the sides drawn after it
    # stay the same)
    rng = np.random.default_rng(3)
    state = rng.bit_generator.state
    w = scene.wind_field(scene.SceneConfig(wind=(0.4, 0.1)), np.arange(50) / 30.0, rng)
    assert np.array_equal(w, np.tile([0.4, 0.1], (50, 1))) and rng.bit_generator.state == state


def test_petals_fall_at_their_coefficient(patterns):
    cfg = scenefile.load_scene(SAMPLES / "scenes" / "cherry_blossom.toml")
    cfg.wind, cfg.gusts, cfg.ground, cfg.leaves = (0.0, 0.0), 0, -100.0, 200
    petals = scene.build_tracks(patterns, cfg)
    cfg.species[0].speed = 1.0
    leaves = scene.build_tracks(patterns, cfg)
    fly = airborne(petals)
    ratio = petals.velocity[..., 1][fly] / leaves.velocity[..., 1][fly]
    np.testing.assert_allclose(ratio[np.abs(leaves.velocity[..., 1][fly]) > 1e-9], 0.6)


def theta_only(sprite) -> np.ndarray:
    """A sprite-mode leaf's rotation by theta about the view axis, without its turn about the long axis."""
    qx = scene.sprite_turns(sprite.front, flips_of(sprite.front)) / 2
    zero = np.zeros_like(qx)
    turn = np.stack([np.cos(qx), -np.sin(qx), zero, zero], axis=-1)  # the inverse of the turn
    return scene.quat_mul(sprite.orientation, turn)


def flips_of(front: np.ndarray) -> np.ndarray:
    flips = np.zeros(front.shape, dtype=bool)
    flips[:, 1:] = front[:, 1:] != front[:, :-1]
    return flips


def test_sprite_swaps_are_turns_that_show_the_papers_side_at_every_frame(patterns):
    _, t = tracks(patterns, leaves=60, duration=4.0)
    q = theta_only(t)
    np.testing.assert_allclose(q[..., 1:3], 0.0, atol=1e-12)  # what is left is theta about the view axis alone
    normal_z = 1 - 2 * (t.orientation[..., 1] ** 2 + t.orientation[..., 2] ** 2)
    np.testing.assert_array_equal(normal_z > 0, t.front)  # the front faces the view axis where the paper shows it
    lag = 0.5 - 0.5 / scene.SPRITE_TURN_FRAMES
    assert np.abs(normal_z).min() >= np.cos(2 * lag * np.pi) - 1e-12  # never nearer edge-on than two lags
    # from key to key the card turns well short of half a revolution (a quaternion dot far from 0 next to float32's
    # rounding, 1e-7), so every player's slerp or nlerp turns it the same way
    dots = np.abs(np.einsum("lfk,lfk->lf", t.orientation[:, 1:], t.orientation[:, :-1]))
    assert dots.min() > 1e-3
    assert flips_of(t.front).sum() > 20


def test_tilt_mode_turns_over_without_jumps(patterns):
    _, flat = tracks(patterns, leaves=40, duration=5.0)
    _, t = tracks(patterns, leaves=40, duration=5.0, mode="tilt")
    # tilt = the rotation left after undoing theta about the view axis (the same draws in both modes)
    qz = theta_only(flat) * np.array([1, -1, -1, -1])  # conjugate of theta about the view axis
    qx = scene.quat_mul(qz, t.orientation)
    np.testing.assert_allclose(qx[..., 2:], 0.0, atol=1e-12)  # only a rotation about the card's long axis
    tilt = np.degrees(2 * np.arctan2(qx[..., 1], qx[..., 0]))
    lean = np.degrees(np.arccos(np.clip(flat.scale[..., 1] / flat.world_scale[:, None], 0, 1)))
    live = t.visible[:, 1:] & t.visible[:, :-1]
    turn = np.abs(np.diff(tilt, axis=1))[live]
    assert turn.max() <= np.abs(np.diff(lean, axis=1))[live].max() + 180.0 / scene.FLIP_FRAMES + 1e-6
    assert tilt.max() > 90.0  # it turns over: the back faces the camera at times
    normal_z = 1 - 2 * (t.orientation[..., 1] ** 2 + t.orientation[..., 2] ** 2)  # > 0: front faces the camera
    np.testing.assert_array_equal(t.front, normal_z >= 0)
    np.testing.assert_allclose(t.scale[..., 1], np.broadcast_to(t.world_scale[:, None], t.scale.shape[:2]))


def test_same_scene_and_seed_same_tracks_other_seed_other(patterns):
    _, a = tracks(patterns, scene=SAMPLES / "scenes" / "autumn_street.toml")
    _, b = tracks(patterns, scene=SAMPLES / "scenes" / "autumn_street.toml")
    _, c = tracks(patterns, scene=SAMPLES / "scenes" / "autumn_street.toml", seed=8)
    for k in ("position", "orientation", "scale", "visible", "front"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    assert not np.array_equal(a.position, c.position)


def binomial_bound(n: int, p: float) -> float:
    """Four standard deviations of a count of n draws that each succeed with probability p."""
    return 4.0 * np.sqrt(n * p * (1.0 - p))


@pytest.mark.parametrize("name", ["autumn_street", "cherry_blossom"])
def test_sample_scenes_follow_their_settings(name):
    path = SAMPLES / "scenes" / f"{name}.toml"
    doc = tomllib.loads(path.read_text(encoding="utf-8"))
    cfg = scenefile.load_scene(path)
    assert cfg.name == name and cfg.background.is_file()
    assert [s.name for s in cfg.species] == [s["name"] for s in doc["species"]]
    t = scene.build_tracks(jsonio.read(cfg.patterns_file, "leafusd.patterns"), cfg)
    n, frames = doc["leaves"], round(doc["duration"] * doc["fps"])
    assert len(t.ids) == n and t.frames == frames and t.mode == doc["mode"]

    # layers: evenly spaced from near to far, c_k = d_0 / d_k, leaves shared evenly, each near its layer's depth
    layers = doc["layers"]
    depths = np.linspace(layers["near"], layers["far"], layers["count"])
    np.testing.assert_allclose(t.depths, depths, rtol=1e-15)
    np.testing.assert_allclose(t.coefficient, depths[0] / depths[t.layer], rtol=1e-15)
    counts = np.bincount(t.layer, minlength=layers["count"])
    assert len(counts) == layers["count"]
    assert np.all(np.abs(counts - n / len(depths)) <= binomial_bound(n, 1 / len(depths)))
    jitter = 0.1 * np.diff(np.r_[depths, depths[-1] + 1.0]).min()  # within a layer, less than the gap to the next
    assert np.all(np.abs(-t.position[..., 2] - depths[t.layer][:, None]) <= jitter + 1e-12)
    # species: shared by weight
    weights = np.array([s.get("weight", dataclass_defaults(scene.Species)["weight"]) for s in doc["species"]])
    share = weights / weights.sum()
    per_species = np.bincount(t.species, minlength=len(weights))
    assert np.all(np.abs(per_species - n * share) <= [binomial_bound(n, p) for p in share])

    # appearing: at_start of the leaves at frame 0 (and those whose random start rounds to it), all of them by
    # the window's end, the late ones above the frame
    at_start, window = doc["appear"]["at_start"], doc["appear"]["window"]
    p0 = at_start + (1 - at_start) / (window * frames)
    assert abs(t.visible[:, 0].sum() - n * p0) <= binomial_bound(n, p0)
    assert t.appear.max() < window * frames
    rows = np.arange(n)
    first = t.position[rows, t.appear]
    half_w, half_h = scene.frame_extent(cfg, -first[:, 2])
    late = t.appear > 0
    assert np.all(first[late, 1] > cfg.camera_height + half_h[late])
    assert np.all(np.abs(first[:, 0]) <= 1.1 * half_w)

    # landing: a leaf is visible from its first frame on; on the ground it rests, still, or is removed
    f = np.arange(frames)[None, :]
    landed = (t.land[:, None] >= 0) & (f >= t.land[:, None])
    removed = landed if doc["ground"]["landing"] == "remove" else np.zeros_like(landed)
    np.testing.assert_array_equal(t.visible, (f >= t.appear[:, None]) & ~removed)
    ground = doc["ground"].get("height", scene.SceneConfig().ground)
    alive = f >= t.appear[:, None]
    assert np.all(t.position[..., 1][landed] == ground) and np.all(t.position[..., 1][alive & ~landed] > ground)
    for i in np.flatnonzero(t.land >= 0):
        assert np.array_equal(t.position[i, t.land[i]:], np.broadcast_to(t.position[i, t.land[i]],
                                                                         t.position[i, t.land[i]:].shape))
    assert (t.land >= 0).any()  # the shot is long enough for some to land, so the checks above are not empty


def test_command_line_overrides_win(patterns):
    cfg = scenefile.load_scene(SAMPLES / "scenes" / "autumn_street.toml", leaves=12, layers=3, fps=24,
                               duration=2.0, seed=99)
    assert (cfg.leaves, len(cfg.depths), cfg.fps, cfg.duration, cfg.seed) == (12, 3, 24, 2.0, 99)


# ------------------------------------------------------------------------------------------- defaults
def dataclass_defaults(cls) -> dict:
    return {f.name: f.default if f.default is not MISSING else f.default_factory() for f in fields(cls)
            if f.default is not MISSING or f.default_factory is not MISSING}


def schema_properties(schema: dict, path: tuple = ()):
    """Every (key path, property) of a schema; an array's items share the array's path."""
    for key, prop in schema.get("properties", {}).items():
        yield path + (key,), prop
        yield from schema_properties(prop, path + (key,))
    if "items" in schema:
        yield from schema_properties(schema["items"], path)


def test_the_schema_states_the_dataclass_defaults():
    stated = {path: prop["default"] for path, prop in schema_properties(schema.load_schema("scene.schema.json"))
              if "default" in prop}
    config, layers, species = (dataclass_defaults(c) for c in (scene.SceneConfig, scene.LayerSpacing, scene.Species))
    expected = {keys: config[name] for keys, name in scenefile.KEYS.items()}
    expected |= {("layers", key): value for key, value in layers.items()}
    expected |= {("species", key): species[key] for key in scenefile.SPECIES_KEYS}
    # None: the key has no value of its own (pixel_size comes from the patterns); [x, y] pairs are tuples here
    expected = {k: list(v) if isinstance(v, tuple) else v for k, v in expected.items() if v is not None}
    assert stated == expected


def test_the_schema_descriptions_leave_the_numbers_to_the_defaults():
    for path, prop in schema_properties(schema.load_schema("scene.schema.json")):
        text = prop.get("description", "")
        assert not re.search(r"\bdefault:? *\[?-?\d", text, re.IGNORECASE), (path, text)
        if "(default)" in text:  # an option named as the default is the stated one
            assert text.startswith(f"{prop['default']} (default)"), (path, text)


def test_a_scene_file_without_keys_gets_the_dataclass_defaults(tmp_path):
    (tmp_path / "empty.toml").write_text("")
    cfg, plain = scenefile.load_scene(tmp_path / "empty.toml"), scene.SceneConfig()
    for f in fields(scene.SceneConfig):
        if f.name not in ("name", "species"):
            assert getattr(cfg, f.name) == getattr(plain, f.name), f.name
    assert cfg.name == "empty" and scenefile.load_scene(None).name == plain.name
    assert [s.name for s in cfg.species] == [s["name"] for s in scenefile.DEFAULT_SPECIES]
    sp = dataclass_defaults(scene.Species)
    assert all(getattr(cfg.species[0], key) == sp[key] for key in scenefile.SPECIES_KEYS)


def test_every_scene_key_sets_its_field(tmp_path):
    sprite = SAMPLES / "sprites" / "maple_00.png"
    (tmp_path / "all.toml").write_text(f"""seed = 4
fps = 25
duration = 3.5
leaves = 7
mode = "tilt"
slow_motion = 2.0
pixel_size = 0.002
[camera]
height = 2.5
fov = 30.0
aspect = 1.5
[ground]
height = -0.5
landing = "remove"
[layers]
mode = "flat"
count = 3
near = 2.0
far = 5.0
[appear]
at_start = 0.6
window = 0.5
[wind]
velocity = [0.2, 0.1]
gusts = 4
gust_velocity = [0.5, 0.3]
gust_duration = 0.75
[[species]]
name = "x"
sprite = "{sprite}"
size = 0.5
speed = 0.7
weight = 3.0
""")
    cfg = scenefile.load_scene(tmp_path / "all.toml")
    doc = tomllib.loads((tmp_path / "all.toml").read_text())
    for keys, name in scenefile.KEYS.items():
        value = doc[keys[0]] if len(keys) == 1 else doc[keys[0]][keys[1]]
        assert getattr(cfg, name) == (tuple(value) if isinstance(value, list) else value), name
        assert getattr(cfg, name) != getattr(scene.SceneConfig(), name), name  # so the check above means something
    assert cfg.depths == [2.0, 3.5, 5.0]
    assert (cfg.species[0].size, cfg.species[0].speed, cfg.species[0].weight) == (0.5, 0.7, 3.0)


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
    with pytest.raises(InputError, match="^patterns: these patterns do not fall"):
        scene.build_tracks(upward, scenefile.load_scene(None))


@pytest.mark.slow
def test_plot_draws_a_scenes_tracks_coloured_by_layer(tmp_path):
    import cv2
    import matplotlib

    from .conftest import run_cli

    path = SAMPLES / "scenes" / "cherry_blossom.toml"
    cfg = scenefile.load_scene(path)
    t = scene.build_tracks(jsonio.read(cfg.patterns_file, "leafusd.patterns"), cfg)
    images = {}
    for limit in ([], ["--limit", "1"]):
        png = tmp_path / f"tracks{len(limit)}.png"
        r = run_cli("plot", str(path), "-o", str(png), *limit)
        assert r.returncode == 0, r.stderr
        images[len(limit)] = cv2.imread(str(png))[..., ::-1].astype(np.float64)  # RGB
    every, one = images[0], images[2]

    # 10 in wide and 10 / aspect + 0.8 in tall (the title's room), at 100 dpi
    h, w = every.shape[:2]
    assert w == 1000 and abs(h - 100 * (10 / cfg.aspect + 0.8)) < 1
    # the axes' box (its spines, the longest dark lines) has the frame's aspect: x spans ±aspect, y ±1
    dark = every.max(axis=2) < 80
    cols = np.flatnonzero(dark.sum(axis=0) >= dark.sum(axis=0).max() / 2)
    rows = np.flatnonzero(dark.sum(axis=1) >= dark.sum(axis=1).max() / 2)
    left, right, top, bottom = cols.min(), cols.max(), rows.min(), rows.max()
    assert abs((right - left) - cfg.aspect * (bottom - top)) <= 2 * (1 + cfg.aspect)  # a pixel at each spine

    # a leaf's path is drawn in its layer's colour at alpha 0.8 over white (the legend's lines are opaque);
    # 8-bit compositing rounds each channel, so a few levels either way
    colours = matplotlib.colormaps["plasma"](np.linspace(0.0, 0.85, len(t.depths)))[:, :3] * 255

    def drawn(img: np.ndarray) -> list[np.ndarray]:
        return [np.abs(img - (0.8 * c + 0.2 * 255)).max(axis=2) <= 4 for c in colours]

    k = t.layer[0]
    others = [j for j in range(len(colours)) if j != k]
    full, single = [m.sum() for m in drawn(every)], [m.sum() for m in drawn(one)]
    assert single[k] > max(single[j] for j in others)  # one leaf drawn: its layer's colour only (and the legend's
    assert all(full[j] > single[j] for j in others)  # edges); every leaf drawn: every layer's colour
    for m in drawn(every):  # clipped to the frame
        ys, xs = np.nonzero(m)
        assert xs.min() >= left and xs.max() <= right and ys.min() >= top and ys.max() <= bottom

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


def test_modes_and_landings_are_the_schemas_and_others_are_refused(patterns):
    props = schema.load_schema("scene.schema.json")["properties"]
    assert list(scene.MODES) == props["mode"]["enum"]
    assert list(scene.LANDINGS) == props["ground"]["properties"]["landing"]["enum"]
    for key, value, message in (("mode", "3d", "mode: '3d' is not one of ['sprite', 'tilt']"),
                                ("landing", "bounce", "ground.landing: 'bounce' is not one of ['rest', 'remove']")):
        cfg = scenefile.load_scene(None, leaves=3, duration=0.5)
        setattr(cfg, key, value)  # past the file's schema, as a caller building a SceneConfig may
        with pytest.raises(InputError, match=re.escape(message)):
            scene.build_tracks(patterns, cfg)


def test_a_negative_seed_is_refused(tmp_path):
    (tmp_path / "s.toml").write_text("seed = -1\n")
    with pytest.raises(InputError, match="seed: -1 is less than the minimum of 0"):
        scenefile.load_scene(tmp_path / "s.toml")


def test_tilt_turn_overs_complete_even_at_the_start(patterns):
    _, flat = tracks(patterns, leaves=60, duration=3.0)
    _, t = tracks(patterns, leaves=60, duration=3.0, mode="tilt")
    qx = scene.quat_mul(theta_only(flat) * np.array([1, -1, -1, -1]), t.orientation)
    tilt = 2 * np.arctan2(qx[..., 1], qx[..., 0])
    lean = np.arccos(np.clip(flat.scale[..., 1] / flat.world_scale[:, None], 0, 1))
    target = np.where(flat.front, lean, np.pi - lean)  # the side each frame shows, squarely
    flips = np.zeros(flat.front.shape, dtype=bool)
    flips[:, 1:] = flat.front[:, 1:] != flat.front[:, :-1]
    recent = np.zeros_like(flips)
    for k in range(scene.FLIP_FRAMES):  # a turn-over is still under way for FLIP_FRAMES frames
        recent[:, k:] |= flips[:, : flips.shape[1] - k]
    settled = t.visible & ~recent
    assert settled.sum() > 1000
    np.testing.assert_allclose(np.angle(np.exp(1j * (tilt - target)))[settled], 0.0, atol=1e-9)


def test_the_scene_does_not_load_the_learning_stage():
    # scene builds tracks from patterns: it needs their columns, not the SOM (nor numba's start-up)
    import subprocess
    import sys

    code = ("import sys, leafusd.scene; leafusd.scene.build_tracks\n"
            "print('numba' in sys.modules, 'leafusd.learn' in sys.modules, 'leafusd.scene.chains' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["False", "False", "True"]


def test_the_model_loads_alone():
    """What the writers and the scene file's reader import, the config, the tracks and the card, loads neither
    the join search, nor the steps of build_tracks, nor the features."""
    import subprocess
    import sys

    code = ("import sys, leafusd.scene.model\n"
            "print(*sorted(m for m in sys.modules if m.startswith('leafusd.')))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["leafusd.scene", "leafusd.scene.model"]


def test_every_public_name_of_the_scene_modules_is_importable_from_the_package():
    from leafusd.scene import build, chains, model

    for module in (model, chains, build):
        public = {n for n, v in vars(module).items() if not n.startswith("_") and n.isupper()
                  or getattr(v, "__module__", None) == module.__name__ and not n.startswith("_")}
        assert {n for n, home in scene._HOME.items() if home == module.__name__.rpartition(".")[2]} == public
        for name in public:
            assert getattr(scene, name) is getattr(module, name), name
    assert set(dir(scene)) >= set(scene.__all__)
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        scene.nothing  # noqa: B018


def test_the_join_search_in_blocks_finds_the_same_joins(patterns, monkeypatch):
    """The tails are compared in blocks of at most JOIN_SEARCH_BYTES of candidates: any block size finds the same
    joins, bit for bit (each distance reads only its own tail and window)."""
    whole = scene.prepare_patterns(patterns)
    for size in (1, 5_000, 200_000):  # one tail a block, a few, most of them
        monkeypatch.setattr(chains, "JOIN_SEARCH_BYTES", size)
        blocks = scene.prepare_patterns(patterns)
        assert np.array_equal(blocks.candidates, whole.candidates) and np.array_equal(blocks.entry, whole.entry)
