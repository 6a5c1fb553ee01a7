"""The functional MJX env: reward sums, auto-reset, bad actions, the speed-limit schedule, the IDs
and the SB3 adapter, on CPU JAX.

One batch of four environments on obstacle_course_2 (deterministic starts: no checkpoint resets,
nominal drag; 0.3 s time limit) is stepped once through MjxVectorEnv (jit(vmap(step))) and shared
by the tests, so the step compiles once:
  env 0  slightly above hover thrust (climbs) -> truncated at the time limit
  env 1  full thrust, full roll and pitch rates -> the reference of env 2
  env 2  the same beyond [-1, 1] (x1.5, x3)      -> clipped to env 1's action
  env 3  hover, NaN action at step 3           -> terminated, flagged, auto-reset
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjquad  # noqa: F401
from mjquad.backends.mjx import MjxVectorEnv, make_env
from mjquad.task.curriculum import speed_limit_mps
from mjquad.backends.sb3_vec import SB3VecEnvAdapter
from mjquad.envs import UnknownEnvIdError, UnknownTrackError, env_ids
from mjquad.quad.params import load_platform
from mjquad.task.config import default_task_config
from mjquad.task.reward import REWARD_TERMS

TRACK = "obstacle_course_2"
ENV_ID = "MjQuad-ObstacleCourse-v0"
TIME_LIMIT_STEPS = 30
NAN_STEP = 3
TASK = dict(checkpoint_reset_probability=0.0, randomize_drag=False,
            time_limit_s=TIME_LIMIT_STEPS * 0.01)
PLATFORM = load_platform()
HOVER_THRUST = 2.0 * PLATFORM.mass_kg * PLATFORM.gravity_m_s2 / PLATFORM.collective_thrust_max_n - 1


def actions_at(step: int) -> np.ndarray:
    """Actions (4, 4) of the four environments at `step` (see the module docstring)."""
    actions = np.array([
        [HOVER_THRUST + 0.02, 0.0, 0.0, 0.0],
        [1.0, 1.0, -1.0, 0.3],
        [1.5, 3.0, -3.0, 0.3],
        [HOVER_THRUST, 0.0, 0.0, 0.0],
    ], dtype=np.float32)
    if step == NAN_STEP:
        actions[3] = [np.nan, 0.0, np.inf, 0.0]
    return actions


@pytest.fixture(scope="module")
def env():
    return make_env(ENV_ID, track=TRACK, **TASK)


@pytest.fixture(scope="module")
def vector_env(env):
    return MjxVectorEnv(env, 4)


@pytest.fixture(scope="module")
def rollout(vector_env):
    """Reset at training progress 0.6 (v_max 7.5), raise it to 0.9 (v_max 20) after step 1 and
    step TIME_LIMIT_STEPS + 2 times."""
    vector_env.set_training_progress(0.6)
    first_obs, reset_info = vector_env.reset(seed=0)
    steps = []
    for step in range(TIME_LIMIT_STEPS + 2):
        if step == 2:
            vector_env.set_training_progress(0.9)
        steps.append(vector_env.step(actions_at(step)))
    return first_obs, reset_info, steps


def test_sizes_and_spaces(env, rollout):
    first_obs, _, steps = rollout
    assert env.observation_size == 34 and env.action_size == 4
    assert first_obs.shape == (4, 34) and first_obs.dtype == np.float32
    obs, reward, terminated, truncated, infos = steps[0]
    assert obs.shape == (4, 34) and reward.shape == terminated.shape == truncated.shape == (4,)
    assert {f"reward/{name}" for name in REWARD_TERMS} <= set(infos)


def test_reward_is_the_sum_of_its_terms(rollout):
    for _, reward, _, _, infos in rollout[2]:
        total = sum(infos[f"reward/{name}"].astype(np.float64) for name in REWARD_TERMS)
        np.testing.assert_allclose(reward, total, rtol=1e-5, atol=1e-4)


def test_deterministic_starts_give_identical_first_observations(rollout):
    first_obs = rollout[0]
    np.testing.assert_array_equal(first_obs[1:], np.broadcast_to(first_obs[0], (3, 34)))
    # the track start hovers: zero velocity, yaw -90 deg (body x along world -y)
    np.testing.assert_allclose(first_obs[0, 0:3], 0.0, atol=1e-6)
    np.testing.assert_allclose(first_obs[0, 3:12].reshape(3, 3)[:, 0], [0.0, -1.0, 0.0],
                               atol=1e-6)


def test_truncation_at_the_time_limit_and_auto_reset(rollout):
    first_obs, _, steps = rollout
    truncated = np.array([step[3][0] for step in steps])
    terminated = np.array([step[2][0] for step in steps])
    assert np.flatnonzero(truncated).tolist() == [TIME_LIMIT_STEPS - 1]
    assert not terminated.any()
    obs, _, _, _, infos = steps[TIME_LIMIT_STEPS - 1]
    np.testing.assert_array_equal(obs[0], first_obs[0])  # the next episode's first observation
    final = infos["final_obs"][0]
    assert infos["_final_obs"][0] and final.shape == (34,)
    assert final[2] > 0.05  # climbing at 0.33 m/s^2 for 0.3 s: ~0.1 m/s up
    previous_obs = steps[TIME_LIMIT_STEPS - 2][0][0]
    assert np.abs(final - previous_obs).max() < 0.05  # one 10 ms step after the previous one


def test_out_of_range_actions_are_clipped(rollout):
    for obs, reward, _, _, _ in rollout[2]:
        np.testing.assert_array_equal(obs[2], obs[1])
        assert reward[2] == reward[1]


def test_nonfinite_action_terminates_with_a_flag(rollout):
    first_obs, _, steps = rollout
    obs, reward, terminated, truncated, infos = steps[NAN_STEP]
    assert terminated[3] and not truncated[3]
    assert infos["nonfinite_action"][3] == 1.0 and infos["non_finite"][3] == 1.0
    assert infos["collision"][3] == 0.0
    coefficients = default_task_config().reward
    assert reward[3] == pytest.approx(coefficients.collision)  # r_C = 1, every other term 0
    np.testing.assert_array_equal(obs[3], first_obs[3])  # auto-reset to the track start
    others = [infos["nonfinite_action"][i] for i in range(3)]
    assert others == [0.0, 0.0, 0.0]
    assert all(step[4]["nonfinite_action"][3] == 0.0 for i, step in enumerate(steps)
               if i != NAN_STEP)


def test_speed_limit_follows_training_progress_at_reset(rollout):
    _, _, steps = rollout
    assert steps[0][4]["speed_limit_mps"].tolist() == [7.5] * 4
    # progress 0.9 from step 2 on: only episodes that start afterwards get v_max = 20 m/s
    after_nan = steps[NAN_STEP][4]["speed_limit_mps"]
    assert after_nan[3] == 20.0 and after_nan[0] == 7.5
    assert steps[TIME_LIMIT_STEPS - 1][4]["speed_limit_mps"][0] == 20.0


def test_speed_limit_of_a_traced_progress():
    # MJX looks v_max up from a float32 progress inside jit: the schedule's steps must fall at
    # the same starts as on the CPU (thesis §4.3 stages: 5 m/s until 0.5, then 7.5 .. 20 m/s).
    schedule = default_task_config().speed_limit_schedule
    lookup = jax.jit(lambda progress: speed_limit_mps(schedule, progress, xp=jnp))
    progress = (-0.1, 0.0, 0.3, 0.4999, 0.5, 0.6, 0.625, 0.7, 0.8, 0.875, 1.0, 1.5)
    assert [float(lookup(jnp.float32(p))) for p in progress] == [
        5.0, 5.0, 5.0, 5.0, 7.5, 7.5, 10.0, 10.0, 15.0, 20.0, 20.0, 20.0]


def test_sb3_adapter_reports_terminal_observation_and_time_limit(vector_env):
    venv = SB3VecEnvAdapter(vector_env)
    venv.seed(3)
    first_obs = venv.reset()
    assert first_obs.shape == (4, 34)
    for step in range(TIME_LIMIT_STEPS):
        venv.step_async(actions_at(step))
        obs, rewards, dones, infos = venv.step_wait()
        if step == NAN_STEP:
            assert dones[3] and infos[3]["TimeLimit.truncated"] is False
            assert infos[3]["terminal_observation"].shape == (34,)
    assert dones[0] and infos[0]["TimeLimit.truncated"] is True
    np.testing.assert_array_equal(obs[0], first_obs[0])
    assert rewards.dtype == np.float32 and len(infos) == 4


def test_ids_and_track_sets():
    families = ["Forest", "Office", "Racing", "ObstacleCourse", "ForestMulti", "ForestRandom",
                "MixedRandom", "MixedTurns", "MixedIndoor", "MixedHallways"]
    assert env_ids() == [f"MjQuad-{family}-{version}" for version in ("v0", "v1")
                         for family in families]
    with pytest.raises(UnknownEnvIdError, match="MjQuad-Forest-v0"):
        make_env("MjQuad-Desert-v0")
    with pytest.raises(UnknownTrackError, match="forest_0, forest_1"):
        make_env("MjQuad-Forest-v0", track="nowhere_9")
    train = make_env("MjQuad-ForestMulti-v0")
    assert train.track_names == tuple(f"forest_gen_{i}" for i in range(7))
    assert np.flatnonzero(train.world.enabled_tracks).tolist() == [0, 1, 2, 4, 5]
    evaluation = make_env("MjQuad-ForestMulti-v0", eval_mode=True)
    assert np.flatnonzero(evaluation.world.enabled_tracks).tolist() == [3, 6]
    assert evaluation.config.reset_probability == 0.0


def test_config_and_platform_are_exposed(env):
    assert env.config.time_limit_s == pytest.approx(0.3)
    assert env.platform_params["mass_kg"] == PLATFORM.mass_kg
