"""Sensor noise: each model changes what a bird senses as specified, and the experiment."""

from dataclasses import replace

import numpy as np
import pytest

from boidlab.core.batch import FlockBatch
from boidlab.core.errors import ConfigError
from boidlab.core.geometry import heading_vectors
from boidlab.core.world import Role, WorldConfig, candidate_moves, make_state
from boidlab.features import get_feature_set
from boidlab.features.base import Snapshot
from boidlab.io.weights import load_weights
from boidlab.policies import LinearQPolicy
from boidlab.policies.flock_rules import FlockRulesConfig, FlockRulesPolicy
from boidlab.policies.noisy import (
    NOISE_KINDS,
    TRACK_MEMORY,
    NoiseConfig,
    NoisyPolicy,
    Sensor,
    parse_noise,
    perceived_flock_v1,
    perceived_flock_v1_reference,
    perceived_rules,
)
from boidlab.reports import noise as noise_reproduce
from boidlab.sim.seeding import Purpose, episode_streams
from boidlab.tasks.flock import SPEC as FLOCK
from boidlab.tasks.flock import (
    FlockConfig,
    evaluate_seeds,
    flock_v4_config,
    flock_v5_like,
    start_flock,
    train_flock,
)
from boidlab.training.batch import train_noisy_seeds
from conftest import assert_readable

CONFIG = FlockConfig()
BIRDS = np.arange(1, 16)


def snapshot(seed: int = 3) -> Snapshot:
    (streams,) = episode_streams(seed, Purpose.EVAL, 1)
    state, _ = start_flock(CONFIG, streams, [Role.LEARNER] * 15)
    return Snapshot.of(state, CONFIG.world)


def batch_of(snaps: list[Snapshot]) -> FlockBatch:
    """The worlds of ``snaps`` as one batch."""
    now = (
        np.stack([getattr(sn.state, a) for sn in snaps])
        for a in ("positions", "headings", "speeds")
    )
    return FlockBatch(*now, 0)


def noisy_learners(features: str, kind: str, strength: float) -> list[NoisyPolicy]:
    """Two fresh learners over ``features`` sensing through one noise model, seeds 1
    and 2."""
    noise = NoiseConfig(kind, strength)
    return [NoisyPolicy(LinearQPolicy(get_feature_set(features)), noise, s) for s in (1, 2)]


@pytest.mark.parametrize("track", [False, True])
@pytest.mark.parametrize("topological", [0, 7])
@pytest.mark.parametrize("kind", NOISE_KINDS)
def test_with_zero_strength_the_observations_are_unchanged(kind, topological, track):
    snap = snapshot()
    sensor = Sensor(NoiseConfig(kind, 0.0, track))
    for _ in range(3):  # a tracking bird's estimates of an unmoving flock stay exact
        view = sensor.view(snap, BIRDS)
    exact = get_feature_set("flock-v1")(snap, BIRDS)
    np.testing.assert_allclose(perceived_flock_v1(snap, BIRDS, view), exact, atol=1e-9)
    rules = FlockRulesPolicy(FlockRulesConfig(topological=topological))
    ours = perceived_rules(rules, snap, BIRDS, view)
    ref = rules.act(snap, BIRDS, np.random.default_rng(0))
    np.testing.assert_allclose(ours.turns, ref.turns, atol=1e-9)
    np.testing.assert_allclose(ours.speed_changes, ref.speed_changes, atol=1e-9)


@pytest.mark.parametrize(
    "features", ["flock-v3", "flock-v4", "flock-v5", "flock-v7", "flock-v8", "flock-v9"]
)
@pytest.mark.parametrize("kind", NOISE_KINDS)
def test_with_zero_strength_the_heading_learners_sense_what_they_compute(kind, features):
    from boidlab.core import backend
    from boidlab.policies.noisy import PERCEIVED

    snap = snapshot()
    view = Sensor(NoiseConfig(kind, 0.0)).view(snap, BIRDS)
    with backend.use_reference():
        exact = get_feature_set(features)(snap, BIRDS)
    np.testing.assert_allclose(PERCEIVED[features](snap, BIRDS, view), exact, atol=1e-9)


def test_flock_v4_senses_its_nearest_among_the_birds_it_sees():
    """Under dropout the neighbourhood is the nearest of those seen: with every other
    bird missed but the leader, the local centroid is the leader's position."""
    from boidlab.features.flock import local_terms, neighbourhood
    from boidlab.policies.noisy import perceived_flock_v4

    snap = snapshot()
    view = Sensor(NoiseConfig("dropout", 1.0)).view(snap, BIRDS)
    got = perceived_flock_v4(snap, BIRDS, view)
    state = snap.state
    cand = candidate_moves(state, BIRDS, snap.world.max_speed)
    rows = np.arange(BIRDS.size)
    lead = view.positions[rows, snap.leader][:, None, :]
    alone = local_terms(
        state.positions[BIRDS],
        state.headings[BIRDS],
        cand.positions,
        cand.headings,
        neighbourhood(
            lead,
            view.predicted[rows, snap.leader][:, None, :],
            view.headings[rows, snap.leader][:, None],
            np.ones((BIRDS.size, 1), dtype=bool),
        ),
    )
    np.testing.assert_allclose(got[..., 3:5], alone, atol=1e-12)


@pytest.mark.parametrize(
    "kind, strength",
    [("gaussian", 0.5), ("dropout", 0.75), ("dropout", 1.0), ("delay", 3.0), ("fov", 270.0)],
)
def test_the_compiled_sensed_flock_v4_is_the_numpy_one_to_the_bit(kind, strength):
    """flock-v4's own features from a view, and flock-v5's (the leader's closeness to
    where each bird senses the leader will be), compiled, one world or a batch of two:
    the NumPy form's numbers (fewer than 7 seen, none but the leader, noisy places)."""
    from boidlab.core import backend
    from boidlab.policies.noisy import (
        perceived_flock_v4,
        perceived_flock_v5,
        sense,
        sensed_flock_v4,
        sensed_flock_v5,
    )

    snaps = [snapshot(3), snapshot(4)]
    sensors = [Sensor(NoiseConfig(kind, strength), seed) for seed in (1, 2)]
    for _ in range(4):  # a past for the delay
        views = [sensor.view(snap, BIRDS) for sensor, snap in zip(sensors, snaps, strict=True)]
    for perceived in (perceived_flock_v4, perceived_flock_v5):
        got = perceived(snaps[0], BIRDS, views[0])
        with backend.use_reference():
            ref = perceived(snaps[0], BIRDS, views[0])
        np.testing.assert_array_equal(got[..., 3:], ref[..., 3:])
        np.testing.assert_allclose(got[..., :3], ref[..., :3], atol=1e-9)
    now = [np.stack([getattr(s.state, a) for s in snaps]) for a in ("positions", "headings")]
    now.append(np.stack([s.state.speeds for s in snaps]))
    pair = [Sensor(NoiseConfig(kind, strength), seed) for seed in (5, 6)]
    view = sense(pair, *now, BIRDS, 0, CONFIG.world)
    v1 = np.zeros((2, BIRDS.size, 91, 4))
    args = (v1, *now, BIRDS, view, 0)
    batched = [sensed_flock_v4(*args, CONFIG.world.max_speed), sensed_flock_v5(*args, CONFIG.world)]
    with backend.use_reference():
        np.testing.assert_array_equal(batched[0], sensed_flock_v4(*args, CONFIG.world.max_speed))
        np.testing.assert_array_equal(batched[1], sensed_flock_v5(*args, CONFIG.world))
    np.testing.assert_array_equal(batched[1][..., :6], batched[0])
    assert (batched[1][..., 6] > 0).any()  # some birds sense the leader close


@pytest.mark.parametrize(
    "kind, strength", [("gaussian", 0.5), ("dropout", 0.75), ("delay", 3.0), ("fov", 270.0)]
)
def test_the_sensed_flock_v7_is_flock_v5_with_its_crash_features_from_the_sensed_flow(
    kind, strength
):
    """flock-v7 from a view: flock-v5's features from the same view, and crash-bird 1
    and 2 recomputed by hand (the centroid of the 15 birds each bird sees nearest, its
    sensed step, each action's outcome from the bird's place less that step, to the
    others where the bird senses them now); compiled and NumPy to the bit, one world
    and a batch of two."""
    from boidlab.core import backend
    from boidlab.features.base import inverse_distance
    from boidlab.policies.noisy import SensedFeatures, perceived_flock_v5, perceived_flock_v7

    snaps = [snapshot(3), snapshot(4)]
    sensors = [Sensor(NoiseConfig(kind, strength), seed) for seed in (1, 2)]
    for _ in range(4):  # a past for the delay
        views = [sensor.view(snap, BIRDS) for sensor, snap in zip(sensors, snaps, strict=True)]
    snap, view = snaps[0], views[0]
    got = perceived_flock_v7(snap, BIRDS, view)
    with backend.use_reference():
        np.testing.assert_array_equal(got, perceived_flock_v7(snap, BIRDS, view))
    np.testing.assert_array_equal(got[..., 2:], perceived_flock_v5(snap, BIRDS, view)[..., 2:])
    own = snap.state.positions[BIRDS]
    rel = view.positions - own[:, None, :]
    d = np.where(view.seen, np.hypot(rel[..., 0], rel[..., 1]), np.inf)
    flow = np.zeros((BIRDS.size, 2))
    for i in range(BIRDS.size):  # by hand, bird by bird
        near = [j for j in np.argsort(d[i], kind="stable")[:15] if view.seen[i, j]]
        if near:
            flow[i] = (view.predicted[i, near] - view.positions[i, near]).mean(axis=0)
    cand = candidate_moves(snap.state, BIRDS, CONFIG.world.max_speed).positions - flow[:, None]
    gap = np.linalg.norm(cand[:, :, None, :] - view.positions[:, None, :, :], axis=-1)
    radius = CONFIG.world.too_close_radius
    gap = np.where(view.seen[:, None, :] & (gap < radius), gap, np.inf)
    two = np.sort(gap, axis=-1)[..., :2]
    crash = np.where(
        np.isfinite(two), inverse_distance(np.where(np.isfinite(two), two, 1), radius), 0
    )
    np.testing.assert_allclose(got[..., :2], crash, atol=1e-9)
    assert (crash > 0).any()

    # the batched form (the one training flies): each world as it is alone
    def policies() -> list[NoisyPolicy]:
        fresh = [
            NoisyPolicy(LinearQPolicy(get_feature_set("flock-v7")), NoiseConfig(kind, strength), s)
            for s in (7, 8)
        ]
        for p, snap_w in zip(fresh, snaps, strict=True):
            for _ in range(4):
                p.sensor.view(snap_w, BIRDS)
        return fresh

    alone = [
        perceived_flock_v7(sn, BIRDS, p.sensor.view(sn, BIRDS))
        for sn, p in zip(snaps, policies(), strict=True)
    ]
    batch = batch_of(snaps)
    together = SensedFeatures.of(policies())(batch, batch.positions, BIRDS, CONFIG.world, None)
    np.testing.assert_array_equal(together, np.stack(alone))


@pytest.mark.parametrize("kind, strength", [("gaussian", 0.5), ("dropout", 0.75)])
def test_the_sensed_flock_v8_is_the_sensed_flock_v7_softened(kind, strength):
    """flock-v8 from a view: flock-v7's from the same view, each closeness feature less
    1 inside its radius (0 outside it); alone and batched, to the bit."""
    from boidlab.policies.noisy import SensedFeatures, perceived_flock_v7, perceived_flock_v8

    snaps = [snapshot(3), snapshot(4)]

    def views() -> list:
        sensors = [Sensor(NoiseConfig(kind, strength), seed) for seed in (1, 2)]
        return [s.view(sn, BIRDS) for s, sn in zip(sensors, snaps, strict=True)]

    v7 = perceived_flock_v7(snaps[0], BIRDS, views()[0])
    v8 = perceived_flock_v8(snaps[0], BIRDS, views()[0])
    close = v7[..., [0, 1, 6]]
    assert (close > 1).any() and (close == 0).any()
    np.testing.assert_array_equal(v8[..., [0, 1, 6]], np.where(close > 0, close - 1.0, 0.0))
    np.testing.assert_array_equal(v8[..., 2:6], v7[..., 2:6])
    fresh = noisy_learners("flock-v8", kind, strength)
    batch = batch_of(snaps)
    together = SensedFeatures.of(fresh)(batch, batch.positions, BIRDS, CONFIG.world, None)
    alone = [perceived_flock_v8(sn, BIRDS, v) for sn, v in zip(snaps, views(), strict=True)]
    np.testing.assert_array_equal(together, np.stack(alone))


@pytest.mark.parametrize("kind, strength", [("gaussian", 0.5), ("delay", 3.0)])
def test_the_sensed_flock_v9_is_the_sensed_flock_v8_pulled_to_the_sensed_leader(kind, strength):
    """flock-v9 from a view: flock-v8's from the same view, its change in distance to the
    leader times the square root of the distance to where the bird senses its leader, in
    too-close radii; alone and batched, to the bit."""
    from boidlab.policies.noisy import SensedFeatures, perceived_flock_v8, perceived_flock_v9

    snaps = [snapshot(3), snapshot(4)]

    def views() -> list:
        sensors = [Sensor(NoiseConfig(kind, strength), seed) for seed in (1, 2)]
        for s, sn in zip(sensors, snaps, strict=True):
            for _ in range(4):  # a delay needs a past
                s.view(sn, BIRDS)
        return [s.view(sn, BIRDS) for s, sn in zip(sensors, snaps, strict=True)]

    view = views()[0]
    v8 = perceived_flock_v8(snaps[0], BIRDS, view)
    v9 = perceived_flock_v9(snaps[0], BIRDS, view)
    own = snaps[0].state.positions[BIRDS]
    sensed = np.linalg.norm(own - view.positions[np.arange(BIRDS.size), snaps[0].leader], axis=-1)
    true = np.linalg.norm(own - snaps[0].state.positions[snaps[0].leader], axis=-1)
    if kind == "gaussian":
        assert not np.allclose(sensed, true)  # the pull grows by what the bird senses
    radius = snaps[0].world.too_close_radius
    grown = v8[..., 2] * np.sqrt(sensed / radius)[:, None]
    np.testing.assert_allclose(v9[..., 2], grown, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(np.delete(v9, 2, -1), np.delete(v8, 2, -1))
    fresh = noisy_learners("flock-v9", kind, strength)
    batch = batch_of(snaps)
    features = SensedFeatures.of(fresh)
    for _ in range(4):
        features(batch, batch.positions, BIRDS, CONFIG.world, None)
    together = features(batch, batch.positions, BIRDS, CONFIG.world, None)
    alone = [perceived_flock_v9(sn, BIRDS, v) for sn, v in zip(snaps, views(), strict=True)]
    np.testing.assert_array_equal(together, np.stack(alone))


def test_a_delayed_view_sees_old_headings():
    snap = snapshot()
    sensor = Sensor(NoiseConfig("delay", 2.0))
    first = sensor.view(snap, BIRDS)
    turned = replace(snap.state, headings=(snap.state.headings + 90.0) % 360.0)
    later = sensor.view(Snapshot.of(turned, snap.world), BIRDS)
    np.testing.assert_array_equal(later.headings, first.headings)  # still the old ones


def test_with_dropout_one_every_neighbour_is_missed_but_the_leader():
    snap = snapshot()
    view = Sensor(NoiseConfig("dropout", 1.0)).view(snap, BIRDS)
    assert view.seen[:, 0].all() and not view.seen[:, 1:].any()
    phi = perceived_flock_v1(snap, BIRDS, view)
    exact = get_feature_set("flock-v1")(snap, BIRDS)
    np.testing.assert_allclose(phi[..., 2], exact[..., 2], atol=1e-9)  # leader-delta intact


def test_gaussian_noise_perturbs_distances_by_about_the_strength():
    snap = snapshot()
    sensor = Sensor(NoiseConfig("gaussian", 0.2), seed=1)
    own = snap.state.positions[BIRDS][:, None, :]
    true = np.linalg.norm(snap.state.positions[None] - own, axis=-1)
    errors = []
    for _ in range(50):
        view = sensor.view(snap, BIRDS)
        seen = np.linalg.norm(view.positions - own, axis=-1)
        mask = true > 1.0
        errors.append((seen[mask] - true[mask]) / true[mask])
    spread = np.concatenate(errors).std()
    assert 0.15 < spread < 0.25 and view.seen[:, 1:].sum() == 15 * 14


def test_a_delay_of_k_steps_shows_the_others_as_they_were_k_steps_ago():
    world = WorldConfig()
    sensor = Sensor(NoiseConfig("delay", 2.0))
    roles = [Role.LEADER, Role.LEARNER, Role.LEARNER]
    states = [
        make_state([[0.0 + t, 0.0], [50.0, 10.0 * t], [90.0, 0.0]], [90, 0, 0], [1, 1, 1], roles)
        for t in range(4)
    ]
    views = [sensor.view(Snapshot.of(s, world), np.array([1])) for s in states]
    assert np.allclose(views[3].positions[0, 0], states[1].positions[0])  # the leader, 2 ago
    assert np.allclose(views[1].positions[0, 2], states[0].positions[2])  # all it has yet


def test_a_blind_sector_hides_the_birds_behind_but_never_the_leader():
    world = WorldConfig()
    roles = [Role.LEADER, Role.LEARNER, Role.LEARNER, Role.LEARNER]
    # bird 1 flies north (heading 0): bird 2 ahead of it, bird 3 and the leader behind
    state = make_state([[0, 100], [0, 0], [0, -50], [0, 50]], [0, 0, 0, 0], [1] * 4, roles)
    view = Sensor(NoiseConfig("fov", 180.0)).view(Snapshot.of(state, world), np.array([1]))
    assert view.seen[0].tolist() == [True, False, True, False]
    view = Sensor(NoiseConfig("fov", 360.0)).view(Snapshot.of(state, world), np.array([1]))
    assert view.seen[0].tolist() == [True, False, False, False]


@pytest.mark.parametrize(
    ("kind", "strength", "message"),
    [
        ("sonar", 0.1, "noise.kind must be one of"),
        ("gaussian", -1.0, "noise.strength must be a number of 0 or more"),
        ("dropout", 1.5, "probability"),
        ("fov", 400.0, "blind angle"),
    ],
)
def test_bad_noise_settings_are_refused(kind, strength, message):
    with pytest.raises(ConfigError, match=message):
        NoiseConfig(kind, strength)


def test_a_learner_trains_under_noise_and_the_same_seed_gives_the_same_weights():
    config = replace(
        CONFIG, episodes=2, steps=60, crowd_episodes=2, follow=replace(CONFIG.follow, episodes=2)
    )

    def run():
        base = LinearQPolicy(
            get_feature_set("flock-v1"), epsilon=0.2, config=config.q, learning=True
        )
        learner = NoisyPolicy(base, NoiseConfig("dropout", 0.5), seed=4)
        return train_flock(config, 4, learner=learner)

    a, b = run(), run()
    assert np.array_equal(a.policy.weights_, b.policy.weights_)
    assert a.policy.n_updates_ == 4 * 60 and not a.policy.learning
    clean = train_flock(config, 4)
    assert not np.array_equal(a.policy.weights_, clean.policy.weights_)


def test_reproduce_noise_writes_the_curves_against_strength(tmp_path, monkeypatch, figures):
    tiny = replace(
        CONFIG, episodes=1, steps=40, crowd_episodes=1, follow=replace(CONFIG.follow, episodes=1)
    )
    monkeypatch.setattr(noise_reproduce, "FlockConfig", lambda **_kw: tiny)
    monkeypatch.setattr(noise_reproduce, "EVAL_STEPS", 30)
    monkeypatch.setattr(
        noise_reproduce, "STRENGTHS", {k: v[:2] for k, v in noise_reproduce.STRENGTHS.items()}
    )
    # Two models (one tracked learner derives another; one keeps a history) and one seed
    # (1): every code path of the report runs, each model's the same; the verdicts over
    # seeds, every flock's at every model, have a test of their own below.
    monkeypatch.setattr(noise_reproduce, "NOISE_KINDS", ("dropout", "delay"))
    results, section = noise_reproduce.reproduce_noise(tmp_path / "noise", [1], progress=False)
    assert set(results["models"]) == {"dropout", "delay"}
    assert set(results["models"]["dropout"]["flocks"]) == set(noise_reproduce.FLOCKS)
    assert (tmp_path / "noise" / "weights" / "flock-v4_dropout_seed1.json").exists()
    # flock-v9 is trained clean only, and flown clean and tracking
    assert (tmp_path / "noise" / "weights" / "flock-v9_clean_seed1.json").exists()
    assert not list((tmp_path / "noise" / "weights").glob("flock-v9_d*"))
    assert "flock-v9 tracking" in section and "flock-v9 trained under it" not in section
    # flock-v5 comes from flock-v6's training, unaveraged: what training it gives
    derived = load_weights(tmp_path / "noise" / "weights" / "flock-v5_dropout_track_seed1.json")
    dropout = NoiseConfig("dropout", noise_reproduce.TRAIN_STRENGTH["dropout"], True)
    (trained,) = train_noisy_seeds(flock_v5_like(tiny), dropout, [1])
    np.testing.assert_array_equal(derived.weights, trained.policy.weights_)
    sep = results["models"]["dropout"]["flocks"]["rules"]["separation"]
    assert len(sep) == 2 and len(sep[0]["per_seed"]) == 1
    assert (tmp_path / "noise" / "noise.png").exists() and "### delay" in section
    assert "noise.png" in figures
    for name, fig in figures.items():
        assert_readable(name, fig)


def test_the_noise_report_flies_each_learner_in_the_world_it_was_trained_in():
    """flock-v8's too-close radius is 1.1 crash radii, not the base's 1.25: its flocks
    (clean, trained under the noise, tracking) fly its own configuration, the rules the
    base's, and every learned flock its learner's."""
    base = noise_reproduce.FlockConfig()
    configs = noise_reproduce.noise_configs(base)
    for flock in ("q_flock-v8", "q_flock-v8_noisy", "q_flock-v8_tracking"):
        flown = noise_reproduce.flown_in(configs, base, flock)
        assert flown.world.too_close_factor == 1.1 and flown.features == "flock-v8"
    assert noise_reproduce.flown_in(configs, base, "rules") is base
    assert base.world.too_close_factor == 1.25
    for flock in noise_reproduce.FLOCKS:
        learner = noise_reproduce.LEARNERS.get(flock.removesuffix("_noisy"))
        flown = noise_reproduce.flown_in(configs, base, flock)
        assert flown is (base if learner is None else configs[learner])


@pytest.mark.parametrize(
    "kind, strength", [("gaussian", 0.2), ("dropout", 0.4), ("fov", 120.0), ("delay", 2)]
)
@pytest.mark.parametrize("n", [3, 16, 40])
def test_the_compiled_perceived_features_are_the_reference_bit_for_bit(kind, strength, n):
    rng = np.random.default_rng(n)
    state = make_state(
        rng.uniform(0, np.sqrt(n * 800.0), (n, 2)),
        rng.uniform(0, 360, n),
        rng.uniform(0, 3, n),
        [Role.LEADER] + [Role.LEARNER] * (n - 1),
    )
    snap = Snapshot.of(state, WorldConfig())
    birds = np.arange(1, n)
    sensor = Sensor(NoiseConfig(kind, strength), seed=1)
    for _ in range(3):
        view = sensor.view(snap, birds)
    phi = perceived_flock_v1(snap, birds, view)
    assert (phi[..., 0] > 0).any()  # some candidates come too close
    ref = perceived_flock_v1_reference(snap, birds, view)
    np.testing.assert_allclose(phi, ref, rtol=0, atol=1e-12)  # on this machine: the same bits


SMALL_V4 = flock_v4_config(
    episodes=2, steps=50, crowd_episodes=1, follow=replace(CONFIG.follow, episodes=2)
)


@pytest.fixture(scope="module")
def small_v4():
    """A small flock-v4 learner trained clean (seed 1)."""
    return train_flock(SMALL_V4, 1)


def test_training_under_a_noise_option_is_the_noise_reports_training():
    options = FLOCK.options_for({"noise": "delay:3"}, train=True)
    assert FLOCK.train is not None
    trained = FLOCK.train(SMALL_V4, 2, options, None, None)
    (report,) = train_noisy_seeds(SMALL_V4, NoiseConfig("delay", 3.0), [2])
    assert np.array_equal(trained.policy.weights_, report.policy.weights_)
    clean = FLOCK.train(SMALL_V4, 2, FLOCK.options_for(train=True), None, None)
    assert not np.array_equal(trained.policy.weights_, clean.policy.weights_)
    weights = FLOCK.weights(trained, SMALL_V4, 2, options)
    assert weights.config["noise"] == {"kind": "delay", "strength": 3.0, "track": False}
    assert "noise" not in FLOCK.weights(clean, SMALL_V4, 2, FLOCK.options_for(train=True)).config


@pytest.mark.parametrize("noise", ["gaussian:0.25", "fov:180"])
def test_a_run_under_a_noise_option_flies_as_the_noise_report_flies_it(noise, small_v4):
    trained = small_v4
    policy = LinearQPolicy(trained.policy.feature_set, trained.policy.weights_)
    kind, strength = noise.split(":")
    run = FLOCK.run(SMALL_V4, policy, 3, 60, {"size": 12, "noise": noise})
    noisy = NoisyPolicy(policy, NoiseConfig(kind, float(strength)), 3)
    report, _ = evaluate_seeds(SMALL_V4, [noisy], 12, [3], 60)
    clean = FLOCK.run(SMALL_V4, policy, 3, 60, {"size": 12})
    for name in ("cohesion", "separation", "polarization"):
        assert np.array_equal(run.metrics[name], report[name][0])
    assert not np.array_equal(run.metrics["cohesion"], clean.metrics["cohesion"])


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("", None),
        (" gaussian:0.1 ", NoiseConfig("gaussian", 0.1)),
        ("fov:90", NoiseConfig("fov", 90.0)),
        ("dropout:0.5:track", NoiseConfig("dropout", 0.5, track=True)),
    ],
)
def test_a_noise_model_is_written_kind_colon_strength(text, expected):
    assert parse_noise(text) == expected


@pytest.mark.parametrize(
    "text", ["gaussian", "sonar:1", "delay:soon", ":2", "gaussian:inf", "fov:90:trak", "fov::track"]
)
def test_a_noise_model_that_is_not_kind_colon_strength_is_refused(text):
    with pytest.raises(ConfigError, match="noise must be none or KIND:STRENGTH"):
        parse_noise(text)


def test_the_viewer_senses_through_the_noise_option_and_its_epsilon_reaches_the_learner(
    small_v4,
):
    from boidlab.apps.live import LiveSpec, make_simulation, set_epsilon

    weights = FLOCK.weights(small_v4, SMALL_V4, 1, FLOCK.options_for(train=True))
    spec = LiveSpec("flock", SMALL_V4, "q", weights, options={"size": 8, "noise": "delay:2"})
    sim = make_simulation(spec, 0)
    (team,) = sim.setup.teams
    assert isinstance(team.policy, NoisyPolicy) and team.policy.noise == NoiseConfig("delay", 2.0)
    set_epsilon(sim, 0.3)
    assert team.policy.base.epsilon == 0.3
    plain = make_simulation(LiveSpec("flock", SMALL_V4, "q", weights, options={"size": 8}), 0)
    assert isinstance(plain.setup.teams[0].policy, LinearQPolicy)


def _straight_flight(t: int, n: int = 12) -> Snapshot:
    """Birds flying straight at their own constant velocities, at step ``t``."""
    rng = np.random.default_rng(7)
    headings, speeds = rng.uniform(0, 360, n), rng.uniform(1, 3, n)
    start = rng.uniform(0, 150, (n, 2))
    vel = speeds[:, None] * heading_vectors(headings)
    state = make_state(start + t * vel, headings, speeds, [Role.LEADER] + [Role.LEARNER] * (n - 1))
    return Snapshot.of(state, CONFIG.world)


def _estimate_error(view, snap: Snapshot, birds: np.ndarray) -> float:
    """Mean distance of the birds each observer sees from where they are."""
    err = np.hypot(*np.moveaxis(view.positions - snap.state.positions[None], -1, 0))
    return float(err[view.seen].mean())


@pytest.mark.parametrize(
    "noise", [NoiseConfig("dropout", 0.6, True), NoiseConfig("delay", 3.0, True)]
)
def test_a_tracking_bird_knows_where_straight_flyers_it_has_missed_or_seen_late_are(noise):
    """Carried forward by the velocity last sensed (and over the delay), the estimates of
    birds flying straight are where the birds are; the raw view is not."""
    birds = np.arange(1, 12)
    tracking, raw = Sensor(noise, seed=2), Sensor(replace(noise, track=False), seed=2)
    for t in range(8):
        snap = _straight_flight(t)
        view, plain = tracking.view(snap, birds), raw.view(snap, birds)
    assert view.seen.sum() > plain.seen.sum() or noise.kind == "delay"
    assert (view.seen | ~plain.seen).all()  # whoever it senses now, and some it remembers
    assert _estimate_error(view, snap, birds) < 1e-9
    if noise.kind == "delay":
        assert _estimate_error(plain, snap, birds) > 1.0
    np.testing.assert_array_equal(view.predicted, view.positions + view.velocities)


def test_a_tracking_bird_forgets_a_bird_it_has_not_sensed_for_its_memory():
    birds = np.arange(1, 12)
    sensor = Sensor(NoiseConfig("dropout", 0.0, True))
    sensor.view(_straight_flight(0), birds)  # sees everyone once
    sensor.noise = NoiseConfig("dropout", 1.0, True)  # then no one but the leader
    for t in range(1, TRACK_MEMORY + 2):
        view = sensor.view(_straight_flight(t), birds)
        remembered = view.seen[:, 1:].sum()
        assert remembered == (11 * 10 if t <= TRACK_MEMORY else 0)  # each the 10 others
    assert view.seen[:, 0].all()  # the leader is never missed


def test_a_tracking_bird_averages_gaussian_errors_out():
    birds = np.arange(1, 12)
    tracking = Sensor(NoiseConfig("gaussian", 0.25, True), seed=3)
    raw = Sensor(NoiseConfig("gaussian", 0.25), seed=3)
    errors = []
    for t in range(40):
        snap = _straight_flight(t)
        view, plain = tracking.view(snap, birds), raw.view(snap, birds)
        if t >= 10:
            errors.append((_estimate_error(view, snap, birds), _estimate_error(plain, snap, birds)))
    tracked, unfiltered = np.mean(errors, axis=0)
    assert tracked < 0.6 * unfiltered  # a gain of 0.3 leaves about 0.42 of the spread


def test_the_noise_report_gives_a_verdict_for_every_learner_at_the_training_strength():
    """Every flock of the report, the training strength flown: each learner trained
    under the noise against itself trained clean, and each tracking flock against its
    learner not tracking (trained under the noise too where the report has it)."""

    def summary(value: float) -> dict:
        return {"mean": value, "ci95": [value - 0.01, value + 0.01], "per_seed": [value] * 3}

    flocks = {
        f: {m: [summary(1.0 + k), summary(2.0 + k)] for m in noise_reproduce.METRICS}
        for k, f in enumerate(noise_reproduce.FLOCKS)
    }
    models = {}
    for kind in NOISE_KINDS:  # every model
        strengths = [0.0, noise_reproduce.TRAIN_STRENGTH[kind]]
        models[kind] = {"strengths": strengths, "trained_at": strengths[1], "flocks": flocks}
    results = {"seeds": [0, 1, 2], "size": 16, "steps": 30, "models": models}
    section = noise_reproduce.noise_report(results, "noise")
    for kind in NOISE_KINDS:
        assert f"### {kind}" in section
    assert section.count("flock-v7 trained under it") >= len(NOISE_KINDS)
    assert "flock-v7 trained clean and tracking what it senses" in section
    assert "flock-v6 trained clean and tracking what it senses" in section
    # flock-v5 and flock-v6, under every model
    assert section.count("trained under the noise and tracking it") == 2 * len(NOISE_KINDS)
