"""The shared task step on a scripted flight: waypoint pass, crash where the SDF says, visible
guiding-path point, truncation, checkpoint store, and NumPy vs JAX (jit) agreement."""

import functools
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjquad.task.checkpoints import EpisodeStart, initial_checkpoint_store
from mjquad.task.config import default_task_config
from mjquad.task.observation import yaw_quaternion
from mjquad.task.step import PhysicsState, TaskContext, begin_episodes, context_as, task_step
from mjquad.task.tracks import build_track_bank

# The trunk sits off the 0.1 m SDF grid and the 0.04 m flight steps, so no test hinges on a tie.
TRUNK_X_M, TRUNK_RADIUS_M, COLLISION_RADIUS_M = 8.013, 0.3, 0.25
STEP_M = 0.04  # scripted flight: 4 m/s at 100 Hz
HOVER = 1700.0


def synthetic_track(name, guiding_path, waypoints, directions, tolerances_m):
    """A track starting at rest at the path's first point, facing +x."""
    return types.SimpleNamespace(
        name=name, scene="synthetic", start_position=np.asarray(guiding_path[0], float),
        start_yaw_rad=0.0, start_velocity=np.zeros(3),
        waypoint_positions=np.asarray(waypoints, float),
        waypoint_directions=np.asarray(directions, float),
        waypoint_tolerances_m=np.asarray(tolerances_m, float),
        guiding_path=np.asarray(guiding_path, float), train=True, eval=True)


def trunk_world(track=None):
    """A straight 20 m track along +x at 1 m height (or `track`) and a vertical trunk standing
    on it."""
    track = track or synthetic_track("line", [[0, 0, 1], [10, 0, 1], [20, 0, 1]],
                                     [[5, 0, 1], [20, 0, 1]], [[1, 0, 0], [1, 0, 0]], [1.0, 1.0])
    origin, spacing = np.array([-2.0, -3.0, -1.0]), 0.1
    axes = [origin[i] + spacing * np.arange(n) for i, n in enumerate((241, 61, 41))]
    x, y, _ = np.meshgrid(*axes, indexing="ij")
    sdf = (np.hypot(x - TRUNK_X_M, y) - TRUNK_RADIUS_M).astype(np.float32)
    # Rays: a 12 x 12 grid over +-45 degrees around body x (the task only needs their directions).
    angles = np.deg2rad(np.linspace(41.25, -41.25, 12))
    el, az = np.meshgrid(angles, angles, indexing="ij")
    rays = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1)
    bank = build_track_bank([track])
    context = TaskContext(bank, sdf, origin, spacing, rays.reshape(144, 3), COLLISION_RADIUS_M,
                          np.array([-2.0, -3.0, -1.0]), np.array([22.0, 3.0, 3.0]))
    return context


def start_at(position, num_envs=1):
    return EpisodeStart(
        track_id=np.zeros(num_envs, np.int32), position_m=np.tile(position, (num_envs, 1)),
        quaternion=np.tile(yaw_quaternion(0.0), (num_envs, 1)), velocity_mps=np.zeros((num_envs, 3)),
        body_rates_radps=np.zeros((num_envs, 3)), rotor_speeds_radps=np.full((num_envs, 4), HOVER),
        next_waypoint=np.zeros(num_envs, np.int32), arclength_m=np.zeros(num_envs),
        drag_coefficients=np.zeros((num_envs, 3)),
        from_checkpoint=np.zeros(num_envs, bool))


def physics_at(x_m, speed_mps=4.0):
    return PhysicsState(np.array([[x_m, 0.0, 1.0]]), np.array([[1.0, 0, 0, 0]]),
                        np.array([[speed_mps, 0.0, 0.0]]), np.zeros((1, 3)), np.full((1, 4), HOVER))


NO_HITS = np.full((1, 144), -1.0)


def fly_positions(config, context, positions, velocities=None, xp=np):
    """Step the task through the given positions (4 m/s along +x, level, unless velocities,
    one per position after the first, say otherwise); the step results. xp=jnp: the jitted
    jax.numpy step, float32."""
    state, _ = begin_episodes(config, context, start_at(positions[0]), NO_HITS, 5.0)
    store = initial_checkpoint_store(context.bank, 1, HOVER)
    step = functools.partial(task_step, config, context)
    if xp is jnp:
        state, store = jax.tree_util.tree_map(jnp.asarray, (state, store))
        _, step = jax_task_step(config, context)
    results = []
    for k, position in enumerate(positions[1:]):
        physics = physics_at(0.0)._replace(position_m=np.array([position], dtype=float))
        if velocities is not None:
            physics = physics._replace(velocity_mps=np.array([velocities[k]], dtype=float))
        results.append(step(state, physics, NO_HITS, store, np.zeros(1)))
        state = results[-1].state
    return results


def scripted_flight(config, context, xp, step_fn=task_step, max_steps=400):
    """Fly straight along +x; return per-step records until the episode ends."""
    state, observation = begin_episodes(config, context, start_at([0.0, 0.0, 1.0]), NO_HITS, 5.0)
    store = initial_checkpoint_store(context.bank, 1, HOVER,
                                     keep_failures=config.checkpoint_failure_focus > 0)
    if xp is jnp:
        state, store = jax.tree_util.tree_map(jnp.asarray, (state, store))
    records = [dict(observation=np.asarray(observation[0]))]
    for k in range(1, max_steps):
        result = step_fn(state, physics_at(k * STEP_M), NO_HITS, store, np.zeros(1))
        state, store = result.state, result.checkpoints
        records.append(dict(
            x=k * STEP_M, observation=np.asarray(result.observation[0]),
            reward=float(result.reward[0]),
            terms={n: float(v[0]) for n, v in result.scaled_terms.items()},
            flags={n: bool(v[0]) for n, v in result.termination._asdict().items()},
            store=jax.tree_util.tree_map(np.asarray, store)))
        if records[-1]["flags"]["terminated"] or records[-1]["flags"]["truncated"]:
            break
    return records


def numpy_step(config, context):
    return lambda state, physics, depths, store, u: task_step(
        config, context, state, physics, depths, store, u, xp=np)


def jax_task_step(config, context):
    """`context` in jax.numpy arrays, and the jitted jax.numpy task step on it (float32)."""
    jax_context = context_as(context, jnp)
    return jax_context, jax.jit(lambda *args: task_step(config, jax_context, *args, xp=jnp))


def scripted_flight_on(backend: str, config, context):
    """scripted_flight with the NumPy step, or with the jitted jax.numpy one (float32)."""
    if backend == "jax":
        jax_context, step = jax_task_step(config, context)
        return scripted_flight(config, jax_context, jnp, step)
    return scripted_flight(config, context, np, numpy_step(config, context))


def test_flight_passes_the_waypoint_and_crashes_where_the_sdf_says():
    config = default_task_config()
    context = trunk_world()
    records = scripted_flight(config, context, np, numpy_step(config, context))
    last = records[-1]
    # Collision when the trunk surface is closer than the collision radius: x > 8.013 - 0.3 - 0.25.
    assert last["flags"]["collision"] and last["flags"]["terminated"]
    assert not last["flags"]["truncated"]
    assert last["x"] == pytest.approx(7.48)
    assert records[-2]["x"] == pytest.approx(7.44) and not records[-2]["flags"]["terminated"]
    assert last["terms"]["collision"] == -150.0
    # The waypoint at x = 5 is passed on the step that reaches its plane, dead centre.
    waypoint_steps = [r for r in records[1:] if r["terms"]["waypoint"] != 0.0]
    assert len(waypoint_steps) == 1
    assert waypoint_steps[0]["x"] == pytest.approx(5.0)
    assert waypoint_steps[0]["terms"]["waypoint"] == pytest.approx(100.0)
    # Every step's reward is the sum of its reported terms.
    for record in records[1:]:
        assert record["reward"] == pytest.approx(sum(record["terms"].values()), abs=1e-9)
    # Progress: 150 * 0.04 m per step at 4 m/s on the path, facing the visible point.
    assert records[10]["terms"]["progress"] == pytest.approx(150.0 * STEP_M)


@pytest.mark.parametrize("backend", ["numpy", "jax"])
def test_a_smaller_training_collision_radius_moves_the_crash_but_not_in_evaluation(backend):
    # With a 0.15 m training sphere the trunk's surface (x = 8.013 - 0.3 = 7.713 m on this line)
    # ends the episode once it is nearer than 0.15 m: not at 7.56 m (0.153 m away), at 7.60 m
    # (0.113 m). eval_mode ignores the curriculum: the platform's 0.25 m, so 7.48 m as above.
    context = trunk_world()
    for eval_mode, crash_x_m in ((False, 7.60), (True, 7.48)):
        config = default_task_config(training_collision_radius_m=0.15, eval_mode=eval_mode)
        records = scripted_flight_on(backend, config, context)
        assert records[-1]["flags"]["collision"] and records[-1]["terms"]["collision"] == -150.0
        assert records[-1]["x"] == pytest.approx(crash_x_m)
        assert not records[-2]["flags"]["terminated"]


def test_visible_point_stops_before_the_trunk_and_waypoint_is_relative():
    config = default_task_config()
    records = scripted_flight(config, trunk_world(), np,
                              numpy_step(config, trunk_world()), max_steps=2)
    first = records[0]["observation"]
    np.testing.assert_allclose(first[12:15], [5.0, 0.0, 0.0])  # next waypoint - position
    # Path samples every 0.5 m; a line of sight is blocked where the SDF drops below the 0.25 m
    # sampling margin, i.e. past x = 8.013 - 0.3 - 0.25 = 7.463: 7.0 m is the last visible one.
    np.testing.assert_allclose(first[15:18], [7.0, 0.0, 0.0])
    np.testing.assert_allclose(first[18:34], 10.0)  # no hits: max range


def test_hovering_is_truncated_at_the_time_limit_and_not_terminated():
    config = default_task_config(time_limit_s=0.05)
    context = trunk_world()
    state, _ = begin_episodes(config, context, start_at([0.0, 0.0, 1.0]), NO_HITS, 5.0)
    store = initial_checkpoint_store(context.bank, 1, HOVER)
    for step in range(1, 6):
        result = task_step(config, context, state, physics_at(0.0, speed_mps=0.0), NO_HITS, store,
                           np.zeros(1))
        state = result.state
        assert bool(result.termination.truncated[0]) == (step == 5)
        assert not bool(result.termination.terminated[0])
    # Hovering below v_min: r_V = 20^(0.5 - 0), reduced by the first-steps factor.
    assert result.scaled_terms["velocity"][0] == pytest.approx(-0.2 * 0.2 * 20.0**0.5)


def test_progress_keeps_to_the_leg_it_is_on_where_the_path_folds_back():
    """A path out 6 m along +x and back 1.6 m beside itself: flying out 0.9 m off the outbound
    leg, nearer the return leg, progress follows the flight (the whole-path search would put it
    at 6 + 1.6 + 3 = 10.6 m at x = 3 and pay for the jump)."""
    fold = synthetic_track("fold", [[0, 0, 1], [6, 0, 1], [6, 1.6, 1], [0, 1.6, 1]],
                           [[6, 0, 1], [0, 1.6, 1]], [[1, 0, 0], [-1, 0, 0]], [1.0, 1.0])
    config = default_task_config(observation="privileged")  # no yaw factor in the progress
    positions = [[0.0, 0.0, 1.0]] + [[k * STEP_M, 0.9, 1.0] for k in range(1, 76)]  # to x = 3 m
    results = fly_positions(config, trunk_world(fold), positions)
    for k, result in enumerate(results, start=1):
        assert result.info["arclength_m"][0] == pytest.approx(k * STEP_M)
        assert result.info["distance_to_path_m"][0] == pytest.approx(0.9)
        # 150 * 0.04 m * (1 - 0.9 / 2).
        assert result.scaled_terms["progress"][0] == pytest.approx(150.0 * STEP_M * 0.55)
    assert not bool(result.termination.terminated[0])


HAIRPIN = synthetic_track("hairpin", [[0, 0, 1], [6, 0, 1], [6, 0.5, 1], [0, 0.5, 1]],
                          [[6, 0, 1], [0, 0.5, 1]], [[1, 0, 0], [-1, 0, 0]], [0.3, 1.0])


def test_progress_stops_at_a_waypoint_not_yet_passed():
    """Turning 2 m short of a hairpin's waypoint onto the way back, 0.5 m beside the way in:
    without the cap at the waypoint (6 m) the search (to furthest + 5 m) would put the drone on
    the return leg at 6 + 0.5 + 2 = 8.5 m and pay for it."""
    config = default_task_config(observation="privileged")
    context = trunk_world(HAIRPIN)
    out = [[k * STEP_M, 0.0, 1.0] for k in range(101)]  # to x = 4 m
    back = [[4.0 - k * STEP_M, 0.5, 1.0] for k in range(1, 26)]  # to x = 3 m on the return leg
    results = fly_positions(config, context, out + back)
    assert results[99].info["arclength_m"][0] == pytest.approx(4.0)
    for result in results[100:]:
        # The closest point of [3, 6] m: the way in, below the drone, 0.5 m off.
        assert result.info["distance_to_path_m"][0] == pytest.approx(0.5)
        assert result.info["arclength_m"][0] <= 4.0 + 1e-9
        assert result.scaled_terms["progress"][0] == 0.0
        assert int(result.info["waypoints_passed"][0]) == 0
    # Passed properly, the waypoint lifts the cap: the way back then counts.
    turn = [[6.0 + 0.04, 0.0, 1.0], [6.04, 0.25, 1.0], [5.9, 0.5, 1.0], [5.5, 0.5, 1.0]]
    results = fly_positions(config, context, out[:-1] + [[5.96, 0.0, 1.0]] + turn)
    assert int(results[-1].info["waypoints_passed"][0]) == 1
    assert results[-1].info["arclength_m"][0] == pytest.approx(6.0 + 0.5 + 0.5)


# office_3's first door in miniature: the way in along +x passes the waypoint at 5.4 m and turns
# back 0.6 m later; the way out starts 0.14 m beside the way in (at 4.72 m) and leaves it slowly.
DOORWAY = synthetic_track("doorway", [[0, 0, 1], [6, 0, 1], [4.72, 0.14, 1], [0, 0.34, 1]],
                          [[5.4, 0, 1], [0, 0.34, 1]], [[1, 0, 0], [-1, 0, 0]], [0.3, 1.0])


def doorway_way_out_arclength_m(x_m, y_m):
    """Arclength of the point of DOORWAY's way out, (6, 0) to (4.72, 0.14), closest to (x, y)."""
    return 6.0 + ((x_m - 6.0) * -1.28 + y_m * 0.14) / np.hypot(1.28, 0.14)


@pytest.mark.parametrize("behind_m, first_paid_x_m", [(1.0, 4.66), (0.25, 5.50)])
def test_progress_on_the_way_back_out_of_a_doorway_waits_for_the_search_window(behind_m,
                                                                                first_paid_x_m):
    """Out to 5.82 m and straight back along the line of the way in, 0.02 m per step. The way
    in is searched down to 5.82 m - b (b = path_search_behind_m): back at x it lies
    (5.82 - b - x) away. The way out lies 0.14 (6 - x) / 1.28 off the line, 0.1088 (6 - x)
    square to itself (times 1.28 / 1.2876). It is nearer, and pays, only once
    x < (5.82 - b - 0.6525) / 0.8912: 4.676 m with the default b = 1 m (the step to 4.66 m,
    1.16 m back), 5.518 m with 0.25 m (the step to 5.50 m, 0.32 m back). Until then nothing is
    paid; then the ground from the furthest point to the way out's closest point is paid at once
    (README, "Speed", office_3)."""
    config = default_task_config(observation="privileged", path_search_behind_m=behind_m)
    out = [k * 0.02 for k in range(292)]  # to 5.82 m
    back = [5.82 - k * 0.02 for k in range(1, 91)]  # to 4.02 m
    results = fly_positions(config, trunk_world(DOORWAY), [[x, 0.0, 1.0] for x in out + back])
    assert int(results[-1].info["waypoints_passed"][0]) == 1
    flown_back = list(zip(back, results[len(out) - 1:]))
    unpaid = [x for x, r in flown_back if r.terms["progress"][0] == 0.0]
    first_x, first = next((x, r) for x, r in flown_back if r.terms["progress"][0] > 0.0)
    assert first_x == pytest.approx(first_paid_x_m)
    assert unpaid == pytest.approx([x for x in back if x > first_paid_x_m + 1e-9])
    # Onto the way out at its closest point.
    closest_out_m = doorway_way_out_arclength_m(first_x, 0.0)
    assert first.info["arclength_m"][0] == pytest.approx(closest_out_m, abs=0.01)
    paid_at_once_m = closest_out_m - 5.82
    assert first.terms["progress"][0] > 0.9 * paid_at_once_m


def test_progress_through_a_doorway_follows_the_direction_of_flight():
    """In along y = 0.08 m (nearer the way out than the way in once past 5.27 m) to 5.82 m at
    4 m/s, then straight back at 4 m/s. Ranked by distance alone, the way out is taken on the
    way in and paid at once; with path_direction_weight_m = 0.5 the leg that runs against the
    velocity is ranked 0.5 m further: the way in is followed to the turn and the way back is paid
    from its first step (README, "Speed", office_3)."""
    out = [[k * 0.02, 0.08, 1.0] for k in range(292)]  # to 5.82 m
    back = [[5.82 - k * 0.02, 0.08, 1.0] for k in range(1, 46)]  # to 4.92 m
    velocities = [[4.0, 0.0, 0.0]] * (len(out) - 1) + [[-4.0, 0.0, 0.0]] * len(back)
    plain = fly_positions(default_task_config(observation="privileged"), trunk_world(DOORWAY),
                          out + back, velocities)
    # Past the waypoint (5.4 m) the plain search jumps onto the way out, 0.5 m and more ahead.
    assert max(r.info["arclength_m"][0] for r in plain[:len(out) - 1]) > 6.5
    config = default_task_config(observation="privileged", path_direction_weight_m=0.5)
    results = fly_positions(config, trunk_world(DOORWAY), out + back, velocities)
    assert int(results[-1].info["waypoints_passed"][0]) == 1
    for (x, _, _), result in zip(out[1:], results):
        assert result.info["arclength_m"][0] == pytest.approx(x)
        # 0.02 m at 4 m/s (s_sp 1), 0.08 m off the path: 0.02 * (1 - 0.08 / 2).
        assert result.terms["progress"][0] == pytest.approx(0.02 * 0.96)
    flown_back = results[len(out) - 1:]
    arclengths = [r.info["arclength_m"][0] for r in flown_back]
    assert arclengths == pytest.approx([doorway_way_out_arclength_m(x, y) for x, y, _ in back])
    assert all(r.terms["progress"][0] > 0.0 for r in flown_back)
    # The first step back is paid from 5.82 m to the way out beside it, 6.21 m.
    assert arclengths[0] - 5.82 == pytest.approx(0.388, abs=1e-3)
    # The MJX backend's jax.numpy step ranks the legs alike, in float32.
    jax_results = fly_positions(config, trunk_world(DOORWAY), out + back, velocities, jnp)
    np.testing.assert_allclose([float(r.info["arclength_m"][0]) for r in jax_results],
                               [r.info["arclength_m"][0] for r in results], atol=1e-5)


def test_progress_pays_only_for_new_ground():
    """Forward to 2 m, back to 1.5 m, forward to 2.5 m on the path: progress is paid for the
    2.5 m reached, once; the steps back and the 0.5 m flown again earn nothing and cost nothing."""
    config = default_task_config(observation="privileged")  # no yaw factor in the progress
    context = trunk_world()
    xs = ([k * STEP_M for k in range(51)] + [2.0 - k * STEP_M for k in range(1, 13)]
          + [1.52 + k * STEP_M for k in range(1, 25)])
    results = fly_positions(config, context, [[x, 0.0, 1.0] for x in xs])
    progress = np.array([r.terms["progress"][0] for r in results])
    assert results[-1].info["arclength_m"][0] == pytest.approx(2.48)
    assert progress.sum() == pytest.approx(2.48)
    assert np.all(progress >= 0.0)
    np.testing.assert_allclose(progress[50:74], 0.0)  # back to 1.52 m, then up to 2.0 m again
    np.testing.assert_allclose(progress[:50], STEP_M)


def test_passing_a_checkpoint_stores_the_state():
    config = default_task_config()
    context = trunk_world()
    records = scripted_flight(config, context, np, numpy_step(config, context), max_steps=40)
    store = records[-1]["store"]
    # Checkpoint 0 (1 m) was passed at x = 1.0 with a zero store draw: it now holds that state.
    np.testing.assert_allclose(store.position_m[0, 0, 0], [1.0, 0.0, 1.0])
    np.testing.assert_allclose(store.velocity_mps[0, 0, 0], [4.0, 0.0, 0.0])
    np.testing.assert_allclose(store.velocity_mps[0, 0, 1], 0.0)  # not reached yet


# The progress term is 150 x a difference of float32 arclengths (~20 m, ulp 1.9e-6): its error
# is a few times 150 * 1.9e-6, so rewards agree to 1e-3 absolute.
REWARD_ATOL_FLOAT32 = 1e-3


@pytest.mark.parametrize("direction_weight_m", [0.0, 0.5])
def test_numpy_and_jax_steps_agree_in_float32(direction_weight_m):
    # On this straight flight the velocity runs along the path, so with the weight the direction
    # term is computed and adds nothing: this case holds the two steps' weighted code alike over
    # a whole flight; the doorway test above checks the ranking itself, on both.
    config = default_task_config(path_direction_weight_m=direction_weight_m)
    context = trunk_world()
    reference = scripted_flight_on("numpy", config, context)
    candidate = scripted_flight_on("jax", config, context)
    assert len(candidate) == len(reference)
    for ours, theirs in zip(candidate, reference):
        np.testing.assert_allclose(ours["observation"], theirs["observation"], rtol=1e-5, atol=1e-5)
        if "reward" in theirs:
            assert ours["flags"] == theirs["flags"]
            assert ours["reward"] == pytest.approx(theirs["reward"], abs=REWARD_ATOL_FLOAT32)
            for name, value in theirs["terms"].items():
                assert ours["terms"][name] == pytest.approx(value, abs=REWARD_ATOL_FLOAT32), name


@pytest.mark.parametrize("backend", ["numpy", "jax"])
def test_a_crash_scores_the_checkpoint_lookback_behind_it(backend):
    # Failure-focused starts: the flight collides at x = 7.48 m (the test above), the furthest
    # arclength it reached on this straight path. 2 m behind it is 5.48 m; the last checkpoint
    # there is checkpoint 4, at 5 m (checkpoint c sits at (c + 1) m).
    config = default_task_config(checkpoint_failure_focus=0.5, checkpoint_failure_lookback_m=2.0,
                                 checkpoint_failure_decay=0.9)
    context = trunk_world()
    records = scripted_flight_on(backend, config, context)
    assert records[-1]["flags"]["collision"] and records[-1]["x"] == pytest.approx(7.48)
    before = records[-2]["store"].failure_score[0, 0]
    scores = records[-1]["store"].failure_score[0, 0]
    np.testing.assert_array_equal(before, 0.0)  # nothing is scored while the episode runs
    expected = np.zeros_like(scores)
    expected[4] = 1.0
    np.testing.assert_allclose(scores, expected)
    # A second crash in the same place: the first decays to 0.9 before the new one adds 1.
    step_fn = numpy_step(config, context)
    state, _ = begin_episodes(config, context, start_at([7.44, 0.0, 1.0]), NO_HITS, 5.0)
    store = initial_checkpoint_store(context.bank, 1, HOVER, keep_failures=True)
    store = store._replace(failure_score=np.asarray(records[-1]["store"].failure_score))
    state = state._replace(next_waypoint=np.array([1], np.int32),  # past the one at 5 m
                           prev_arclength_m=np.array([7.44]), furthest_arclength_m=np.array([7.44]))
    result = step_fn(state, physics_at(7.48), NO_HITS, store, np.zeros(1))
    assert result.termination.collision[0]
    np.testing.assert_allclose(result.checkpoints.failure_score[0, 0, 4], 0.9 + 1.0)
