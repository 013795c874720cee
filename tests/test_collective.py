"""The classic models of collective motion (Vicsek, Couzin, topological neighbours) and
the metrics of real flocks: known answers, oracles, and the compiled kernels against
their NumPy references."""

from __future__ import annotations

import contextlib
import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from boidlab.core import backend
from boidlab.core.errors import ConfigError
from boidlab.core.neighbours import check_topological
from boidlab.core.periodic import minimum_image, periodic_pairs, wrap
from boidlab.metrics import collective
from boidlab.policies.couzin import CouzinConfig, CouzinFlight, couzin_step
from boidlab.policies.vicsek import (
    MAX_NOISE,
    VicsekConfig,
    box_side,
    order_parameter,
    simulate_vicsek,
    vicsek_step,
    vicsek_step_reference,
)
from conftest import assert_readable


def _angle_diff(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs((a - b + 180.0) % 360.0 - 180.0).max())


# ------------------------------------------------------------------ periodic box


def test_periodic_pairs_are_the_brute_force_minimum_image() -> None:
    rng = np.random.default_rng(3)
    box, radius = 5.0, 1.3
    pos = rng.random((120, 2)) * box
    i, j, d = periodic_pairs(pos, radius, box)
    # every pair by brute force over the 9 images
    want = {}
    for a, b in itertools.combinations(range(len(pos)), 2):
        dist = min(
            np.linalg.norm(pos[b] + np.array([sx, sy]) * box - pos[a])
            for sx in (-1, 0, 1)
            for sy in (-1, 0, 1)
        )
        if dist < radius:
            want[(a, b)] = dist
    assert list(zip(i.tolist(), j.tolist(), strict=True)) == sorted(want)
    np.testing.assert_allclose(d, [want[k] for k in sorted(want)], rtol=0, atol=1e-12)
    assert np.all(np.abs(minimum_image(pos[j] - pos[i], box)) <= box / 2)


def test_wrap_never_returns_the_box_side() -> None:
    assert np.all(wrap(np.array([[-1e-18, 5.0], [10.0, -5.0]]), 5.0) < 5.0)


# ------------------------------------------------------------------ Vicsek


def _vicsek_state(rng: np.random.Generator, b: int, n: int, box: float):
    return rng.random((b, n, 2)) * box, rng.random((b, n)) * 360.0


@pytest.mark.parametrize(("n", "box"), [(300, 8.0), (30, 2.5), (5, 1.0)])
def test_vicsek_kernel_is_its_reference(n: int, box: float) -> None:
    """Cell grid (box >= 3 radii) and all pairs (smaller boxes) against the k-d tree."""
    rng = np.random.default_rng(n)
    pos, head = _vicsek_state(rng, 3, n, box)
    noise = np.array([0.0, 2.0, MAX_NOISE])
    draws = rng.random((3, n))
    cfg = VicsekConfig()
    fast = vicsek_step(pos, head, box, cfg, noise, draws)
    with backend.use_reference():
        ref = vicsek_step(pos, head, box, cfg, noise, draws)
    np.testing.assert_allclose(fast[0], ref[0], rtol=0, atol=1e-9)
    assert _angle_diff(fast[1], ref[1]) < 1e-9
    np.testing.assert_array_equal(
        vicsek_step_reference(pos, head, box, cfg, noise, draws)[1], ref[1]
    )


def test_vicsek_without_noise_stays_aligned() -> None:
    rng = np.random.default_rng(0)
    n, box = 200, box_side(200, 4.0)
    pos = rng.random((1, n, 2)) * box
    head = np.full((1, n), 37.0)
    cfg = VicsekConfig(noise=0.0)
    for _ in range(100):
        pos, head = vicsek_step(pos, head, box, cfg, np.zeros(1), rng.random((1, n)))
    assert order_parameter(head)[0] == pytest.approx(1.0, abs=1e-12)


def test_vicsek_at_maximal_noise_is_disordered() -> None:
    """At eta = 2 pi every heading is uniform: the order parameter is about
    sqrt(pi) / 2 / sqrt(N) on average."""
    n = 400
    order = simulate_vicsek(
        VicsekConfig(), n, box_side(n, 4.0), np.array([MAX_NOISE]), [0, 1], 300, 200
    )
    assert order.mean() < 2.0 / math.sqrt(n)
    assert order.mean() > 0.4 / math.sqrt(n)


def test_vicsek_orders_at_low_noise_and_sharpens_with_n() -> None:
    noise = np.array([0.3, MAX_NOISE * 0.65, MAX_NOISE])
    small = simulate_vicsek(VicsekConfig(), 40, box_side(40, 4.0), noise, [0, 1], 600, 300)
    large = simulate_vicsek(VicsekConfig(), 250, box_side(250, 4.0), noise, [0, 1], 600, 300)
    assert small[0].mean() > 0.9 and large[0].mean() > 0.9
    assert small[2].mean() < 0.2 and large[2].mean() < 0.2
    assert large[1].mean() < small[1].mean()  # the larger flock falls further by then


def test_vicsek_world_flies_the_same_in_any_batch() -> None:
    cfg, n = VicsekConfig(), 50
    box = box_side(n, 4.0)
    together = simulate_vicsek(cfg, n, box, np.array([1.0, 3.0]), [4, 5], 50, 10)
    alone = simulate_vicsek(cfg, n, box, np.array([1.0, 3.0]), [5], 50, 10)
    assert together[:, 1].tolist() == alone[:, 0].tolist()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"noise": 7.0}, "vicsek.noise must be in [0, 2 pi]"),
        ({"noise": -0.1}, "vicsek.noise must be in [0, 2 pi]"),
        ({"periodic": False}, "periodic box"),
    ],
)
def test_vicsek_refuses_bad_settings_in_one_sentence(change: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        VicsekConfig(**change)


# ------------------------------------------------------------------ Couzin


def _one_step(cfg: CouzinConfig, pos: list, head: list) -> np.ndarray:
    p = np.array([pos], dtype=np.float64)
    h = np.array([head], dtype=np.float64)
    z = np.zeros_like(h)
    fast = couzin_step(p, h, cfg, z)
    with backend.use_reference():
        ref = couzin_step(p, h, cfg, z)
    np.testing.assert_array_equal(fast[1], ref[1])
    return fast[1][0]


def test_couzin_repulsion_overrides_orientation_and_attraction() -> None:
    """Bird 0 (heading north) has bird 1 in its repulsion zone to its east, bird 2 in its
    orientation zone heading south-west and bird 3 in its attraction zone: it turns
    away from bird 1 (west, 270) and heeds no other."""
    cfg = CouzinConfig(noise=0.0, turning_rate=3600.0, field_of_view=360.0)
    new = _one_step(cfg, [[0, 0], [0.5, 0], [0, -2], [0, -10]], [0, 0, 225, 0])
    assert new[0] == pytest.approx(270.0)
    # without bird 1, it takes the mean of its own and bird 2's heading with bird 3's
    # direction (north), half each
    new = _one_step(cfg, [[0, 0], [50, 50], [0, -2], [0, -10]], [0, 0, 225, 0])
    u_o = np.array(
        [np.sin(np.radians(0)) + np.sin(np.radians(225)), -np.cos(0) - np.cos(np.radians(225))]
    )
    want = u_o / np.linalg.norm(u_o) + np.array([0.0, -1.0])
    assert new[0] == pytest.approx(np.degrees(np.arctan2(want[0], -want[1])) % 360.0)


def test_couzin_blind_angle_hides_a_bird_exactly_behind() -> None:
    cfg = CouzinConfig(noise=0.0, turning_rate=3600.0, field_of_view=270.0)
    behind = [[0, 0], [0, 5]]  # y grows to the south: bird 1 is behind a north-flying bird 0
    assert _one_step(cfg, behind, [0, 0])[0] == pytest.approx(0.0)  # sees nobody, flies on
    seeing = replace(cfg, field_of_view=360.0)
    assert _one_step(seeing, behind, [0, 0])[0] == pytest.approx(180.0)  # turns to it


def test_couzin_turns_at_most_its_turning_rate() -> None:
    cfg = CouzinConfig(noise=0.0, field_of_view=360.0)  # 40 degrees/s, tau 0.1: 4 a step
    assert _one_step(cfg, [[0, 0], [1, 5]], [0, 0])[0] == pytest.approx(4.0)  # towards 169
    assert _one_step(cfg, [[0, 0], [-1, 5]], [0, 0])[0] == pytest.approx(356.0)


@pytest.mark.parametrize(
    "cfg",
    [
        CouzinConfig(),
        CouzinConfig(field_of_view=360.0, orientation=2.0, attraction=6.0),
        CouzinConfig(topological=4),
        CouzinConfig(topological=1, field_of_view=200.0),
    ],
)
def test_couzin_kernel_is_its_reference(cfg: CouzinConfig) -> None:
    rng = np.random.default_rng(1)
    pos = rng.random((3, 40, 2)) * 8.0
    pos[0, 1] = pos[0, 0]  # two birds on the same spot
    head = rng.random((3, 40)) * 360.0
    noise = rng.standard_normal((3, 40)) * 3.0
    fast = couzin_step(pos, head, cfg, noise)
    with backend.use_reference():
        ref = couzin_step(pos, head, cfg, noise)
    np.testing.assert_allclose(fast[0], ref[0], rtol=0, atol=1e-9)
    assert _angle_diff(fast[1], ref[1]) < 1e-9


def test_topological_neighbours_are_the_k_nearest_visible_by_brute_force() -> None:
    """With k = 1 and attraction alone, each bird turns (unlimited) straight at its nearest
    visible other bird outside the repulsion zone, however far it is."""
    rng = np.random.default_rng(7)
    n = 25
    pos = rng.random((1, n, 2)) * 200.0
    head = rng.random((1, n)) * 360.0
    cfg = CouzinConfig(
        noise=0.0, turning_rate=3600.0, orientation=1.0 + 1e-9, attraction=2.0, topological=1
    )
    new = couzin_step(pos, head, cfg, np.zeros((1, n)))[1][0]
    for i in range(n):
        d = pos[0] - pos[0, i]
        dist = np.linalg.norm(d, axis=1)
        u = np.array([np.sin(np.radians(head[0, i])), -np.cos(np.radians(head[0, i]))])
        visible = (dist > 1.0) & (d @ u >= np.cos(np.radians(135.0)) * dist)
        visible[i] = False
        if not visible.any():
            assert new[i] == pytest.approx(head[0, i])
            continue
        j = int(np.flatnonzero(visible)[np.argmin(dist[visible])])
        assert new[i] == pytest.approx(np.degrees(np.arctan2(d[j, 0], -d[j, 1])) % 360.0)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"orientation": 0.5}, "ordered repulsion < orientation < attraction"),
        ({"orientation": 20.0}, "ordered repulsion < orientation < attraction"),
        ({"noise": 7.0}, "couzin.noise must be in"),
        ({"field_of_view": 400.0}, "at most 360"),
        ({"topological": -1}, "couzin.topological"),
    ],
)
def test_couzin_refuses_bad_settings_in_one_sentence(change: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        CouzinConfig(**change)


@pytest.mark.parametrize(("k", "n"), [(0, 10), (10, 10), (11, 10)])
def test_topological_k_must_be_between_one_and_the_flock(k: int, n: int) -> None:
    with pytest.raises(ConfigError, match="1 <= k < N"):
        check_topological(k, n)
    if k >= 1:
        with pytest.raises(ConfigError, match="1 <= k < N"):
            couzin_step(
                np.zeros((1, n, 2)), np.zeros((1, n)), CouzinConfig(topological=k), np.zeros((1, n))
            )


def test_topological_pairs_are_each_birds_k_nearest_by_brute_force() -> None:
    from boidlab.core.neighbours import topological_pairs

    rng = np.random.default_rng(3)
    for n in (5, 40, 400):  # all pairs, then the k-d tree
        pos = rng.random((n, 2)) * 300.0
        src, dst, dist = topological_pairs(pos, 4)
        d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
        np.fill_diagonal(d, np.inf)
        expected = np.argsort(d, axis=1, kind="stable")[:, :4]
        np.testing.assert_array_equal(src, np.repeat(np.arange(n), 4))
        np.testing.assert_array_equal(dst.reshape(n, 4), expected)
        np.testing.assert_allclose(dist, np.take_along_axis(d, expected, axis=1).ravel())


@pytest.mark.parametrize("fast", [True, False])
def test_a_topological_reynolds_bird_heeds_its_nearest_however_far(fast: bool) -> None:
    """Two clumps farther apart than the neighbourhood radius: metric birds flock within
    their own clump; with k at least the clump's size, a bird's neighbours reach into
    the other clump. With k = N - 1 the topological flock is the metric flock with a
    radius that takes in everyone."""
    from boidlab.core.world import WorldConfig, make_state
    from boidlab.features.base import Snapshot
    from boidlab.policies.flock_rules import FlockRulesConfig, FlockRulesPolicy

    rng = np.random.default_rng(0)
    pos = np.concatenate([rng.normal(0, 20, (8, 2)), rng.normal((600, 0), 20, (8, 2))])
    state = make_state(pos, rng.uniform(0, 360, 16), rng.uniform(1, 3, 16), [0] + [1] * 15)
    world = WorldConfig()
    birds = np.arange(1, 16)

    def act(k: int, w: WorldConfig = world) -> np.ndarray:
        policy = FlockRulesPolicy(FlockRulesConfig(topological=k))
        if fast:
            return policy.act(Snapshot.of(state, w), birds, rng).turns
        with backend.use_reference():
            return policy.act(Snapshot.of(state, w), birds, rng).turns

    metric, near, far = act(0), act(3), act(10)
    assert np.abs(metric - far).max() > 1.0  # the far clump pulls
    assert not np.allclose(metric, near)
    everyone = WorldConfig(neighbour_radius=1e6)
    np.testing.assert_allclose(act(15), act(0, everyone), atol=1e-9)


def test_the_reynolds_topological_k_is_checked() -> None:
    from boidlab.core.world import WorldConfig, make_state
    from boidlab.features.base import Snapshot
    from boidlab.policies.flock_rules import FlockRulesConfig, FlockRulesPolicy

    with pytest.raises(ConfigError, match="topological"):
        FlockRulesConfig(topological=-1)
    state = make_state(np.arange(10.0).reshape(5, 2) * 40, np.zeros(5), np.ones(5), [0, 1, 1, 1, 1])
    policy = FlockRulesPolicy(FlockRulesConfig(topological=5))
    for path in (backend.use_reference, None):
        with path() if path else contextlib.nullcontext():
            with pytest.raises(ConfigError, match="1 <= k < N"):
                policy.act(Snapshot.of(state, WorldConfig()), np.arange(1, 5), None)


def test_couzin_forms_a_mill_and_a_parallel_group() -> None:
    """The states the experiment reports, in small: a narrow orientation zone mills, a
    wide one flies parallel (the report's turning rate)."""
    from boidlab.reports.biology import COUZIN, COUZIN_START_SPACING, _start_radius

    found = {}
    for width in (2.0, 12.0):
        flight = CouzinFlight([0, 1, 2], 100, _start_radius(100, COUZIN_START_SPACING))
        cfg = COUZIN.with_orientation_width(width)
        mill, order = [], []
        for t in range(1500):
            flight.step(cfg)
            if t >= 1000 and t % 10 == 0:
                mill += [
                    collective.milling(p, h)
                    for p, h in zip(flight.positions, flight.headings, strict=True)
                ]
                order += order_parameter(flight.headings).tolist()
        found[width] = (float(np.mean(mill)), float(np.mean(order)))
    assert found[2.0][0] > 0.5 and found[2.0][1] < 0.3
    assert found[12.0][1] > 0.6 and found[12.0][0] < 0.3


# ------------------------------------------------------------------ metrics of real flocks


def test_milling_of_a_ring_is_one_and_of_a_parallel_group_near_zero() -> None:
    a = np.linspace(0, 2 * np.pi, 36, endpoint=False)
    ring = np.stack([10 * np.cos(a), 10 * np.sin(a)], axis=1)
    tangent = np.degrees(np.arctan2(-np.sin(a), -np.cos(a))) % 360.0  # along (-sin, cos)
    assert collective.milling(ring, tangent) == pytest.approx(1.0)
    assert collective.milling(ring + 5.0, (tangent + 180.0) % 360.0) == pytest.approx(1.0)
    grid = np.stack(np.meshgrid(np.arange(6.0), np.arange(6.0)), -1).reshape(-1, 2)
    assert collective.milling(grid, np.full(36, 45.0)) < 1e-12


def test_anisotropy_sees_neighbours_beside_or_ahead() -> None:
    """A row across the direction of motion: neighbours beside, gamma 1; a file along it:
    neighbours ahead and behind, gamma 0."""
    row = np.stack([np.arange(10.0), np.zeros(10)], axis=1)  # along x (east)
    assert collective.anisotropy(row, np.zeros(10)) == pytest.approx(1.0)  # flying north
    assert collective.anisotropy(row, np.full(10, 90.0)) == pytest.approx(0.0, abs=1e-12)
    rng = np.random.default_rng(0)
    scattered = rng.random((4000, 2)) * 100
    assert (
        abs(
            np.mean([collective.anisotropy(scattered, np.full(4000, h)) for h in range(0, 180, 15)])
            - 0.5
        )
        < 0.15
    )


def test_correlation_of_independent_headings_is_near_zero() -> None:
    rng = np.random.default_rng(2)
    n = 3000
    pos = rng.random((n, 2)) * 100
    head = rng.random(n) * 360.0
    r, c = collective.velocity_correlation(pos, head, np.ones(n), 50.0, 10)
    assert np.all(np.abs(c[1:]) < 0.02)
    assert r[0] == pytest.approx(2.5)


def test_correlation_of_a_rotating_flock_changes_sign_once() -> None:
    """Headings that turn steadily across the flock: near birds agree, far ones disagree,
    so C(r) starts positive, crosses zero once, and the length is where it does."""
    x = np.linspace(0, 100, 400)
    pos = np.stack([x, np.zeros_like(x)], axis=1)
    head = 90.0 + 60.0 * (x / 100 - 0.5)
    r, c = collective.velocity_correlation(pos, head, np.ones_like(x), 100.0, 20)
    xi = collective.correlation_length(r, c)
    assert c[0] > 0 > c[-1]
    assert 20 < xi < 50


def test_correlation_kernel_is_its_reference() -> None:
    rng = np.random.default_rng(5)
    pos = rng.random((700, 2)) * 60
    head = rng.random(700) * 90
    speed = 1 + rng.random(700)
    fast = collective.velocity_correlation(pos, head, speed, 30.0, 12)
    with backend.use_reference():
        ref = collective.velocity_correlation(pos, head, speed, 30.0, 12)
    np.testing.assert_allclose(fast[1], ref[1], rtol=1e-9, atol=1e-12)


def test_largest_group_and_nearest_distances() -> None:
    pos = np.array([[0.0, 0], [1, 0], [2, 0], [10, 0], [11, 0]])
    assert collective.largest_group(pos, 1.5).tolist() == [0, 1, 2]
    np.testing.assert_allclose(collective.nearest_neighbour_distances(pos), [1, 1, 1, 1, 1])
    assert collective.flock_diameter(pos) == pytest.approx(2 * (11 - 4.8))


# ------------------------------------------------------------------ reproduce biology


def test_reproduce_biology_writes_its_report_figures_and_results(tmp_path, figures) -> None:
    import json

    from boidlab.reports.biology import BiologySettings, reproduce_biology
    from boidlab.reports.reproduce import EXPERIMENTS

    assert EXPERIMENTS["biology"] is reproduce_biology
    tiny = BiologySettings(
        vicsek_sizes=(20, 40),
        vicsek_noise_points=4,
        vicsek_steps=60,
        vicsek_density_box=4.0,
        vicsek_densities=(0.5, 2.0),
        couzin_size=20,
        couzin_widths=(1.0, 8.0),
        couzin_stage_steps=40,
        spreads=(1.0, 8.0),
        density_steps=40,
        table_steps=40,
        topological_k=3,
    )
    results, section = reproduce_biology(
        tmp_path / "biology", [0, 1], progress=False, settings=tiny
    )
    json.dumps(results)  # all of it serialisable
    for name in ("vicsek", "couzin", "couzin_snapshots", "topological", "correlation"):
        assert (tmp_path / "biology" / f"{name}.png").stat().st_size > 10_000
        assert_readable(name, figures[f"{name}.png"])
    assert set(results["vicsek"]["by_size"]) == {"20", "40"}
    assert len(results["vicsek"]["by_size"]["20"]["order"]) == 4
    assert set(results["couzin"]) >= {"orientation_zone", "increasing", "decreasing"}
    assert len(results["couzin"]["decreasing"]["milling"]) == 2
    table = results["table"]["models"]
    assert set(table["Vicsek"]) == {"16", "64", "256"}
    assert set(table["Reynolds flock"]["16"]) == set(results["table"]["metrics"])
    assert all(results["table"]["starlings"][m]["source"] for m in results["table"]["metrics"])
    assert "### Couzin et al. (2002) in 2D" in section and "Starlings:" in section


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["model", "vicsek", "--set", "noise=7"], "vicsek.noise must be in [0, 2 pi]"),
        (["model", "vicsek", "--set", "periodic=false"], "defined in a periodic box"),
        (["model", "couzin", "--set", "orientation=0.5"], "repulsion < orientation < attraction"),
        (["model", "couzin", "--topological", "0"], "1 <= k < N birds, got k=0"),
        (["model", "couzin", "--birds", "10", "--topological", "10"], "got k=10 with N=10"),
        (["model", "couzin", "--set", "zone=3"], "has no field 'zone'"),
    ],
)
def test_model_command_refuses_bad_input_in_one_sentence(capsys, argv, message) -> None:
    from boidlab.cli.main import main

    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1


def test_model_command_prints_the_order(capsys) -> None:
    from boidlab.cli.main import main

    assert main(["model", "vicsek", "--birds", "50", "--steps", "50", "--set", "noise=0"]) == 0
    out = capsys.readouterr().out
    assert float(out.split("order parameter")[1].split()[0]) > 0.5
    assert main(["model", "couzin", "--birds", "20", "--steps", "20", "--topological", "3"]) == 0
    assert "milling" in capsys.readouterr().out
