"""The MuJoCo CPU environments: Gymnasium/SB3 checkers, IDs, actions, rendering, a scripted
crash into a forest trunk, batched == single, and the SB3 VecEnv adapter."""

import os
import subprocess
import sys
import textwrap

import gymnasium
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gymnasium_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from mjquad.backends.mujoco_cpu import ActionError, MjQuadEnv, MjQuadVectorEnv
from mjquad.backends.sb3_vec import SB3VecEnvAdapter
from mjquad.envs import UnknownTrackError, env_ids, register_envs
from mjquad.task.config import default_task_config

register_envs()


def hover_action(env) -> np.ndarray:
    """Normalized action of hover thrust and zero body rates."""
    platform = env.unwrapped.world.platform
    return np.array([2.0 * platform.hover_thrust_n / platform.collective_thrust_max_n - 1.0,
                     0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def forest_env():
    env = gymnasium.make("MjQuad-Forest-v0")
    yield env
    env.close()


def test_every_id_is_registered_and_unknown_tracks_list_the_available_ones():
    assert set(env_ids()) <= set(gymnasium.registry)
    families = {"Forest", "Office", "Racing", "ObstacleCourse", "ForestMulti", "ForestRandom",
                "MixedRandom", "MixedTurns", "MixedIndoor", "MixedHallways"}
    assert {f"MjQuad-{family}-{version}" for family in families
            for version in ("v0", "v1")} == set(env_ids())
    with pytest.raises(UnknownTrackError, match="available tracks: .*forest_1"):
        gymnasium.make("MjQuad-Forest-v0", track="forest_99")


def test_versions_give_their_task_configs():
    v0 = gymnasium.make("MjQuad-Office-v0").unwrapped.config
    v1 = gymnasium.make("MjQuad-Office-v1", eval_mode=True).unwrapped.config
    assert (v0.over_speed, v0.speed_limit_schedule[-1]) == ("exponential", (0.875, 20.0))
    assert (v1.over_speed, v1.speed_limit_schedule[-1], v1.eval_mode) == (
        "saturating", (0.6, 20.0), True)
    vector = gymnasium.make_vec("MjQuad-Office-v1", num_envs=2,
                                vectorization_mode="vector_entry_point")
    assert vector.config.over_speed == "saturating"
    vector.close()


def test_spaces_metadata_and_both_checkers(forest_env):
    env = forest_env.unwrapped
    assert env.observation_space.shape == (34,)
    assert env.action_space.low.tolist() == [-1.0] * 4 and env.action_space.high.tolist() == [1.0] * 4
    assert env.metadata["render_fps"] == 100  # 1 / control_dt
    assert env.track_names == ("forest_0",)
    gymnasium_check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=False)


def test_non_finite_actions_raise_and_out_of_range_are_clipped(forest_env):
    forest_env.reset(seed=3)
    with pytest.raises(ActionError, match="not finite"):
        forest_env.step(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError):
        forest_env.step(np.array([0.0, 0.0, np.inf, 0.0]))
    clipped_obs, clipped_reward = [], []
    for action in ([5.0, -3.0, 2.0, 0.0], [1.0, -1.0, 1.0, 0.0]):
        forest_env.reset(seed=3)
        obs, reward, *_ = forest_env.step(np.array(action))
        clipped_obs.append(obs)
        clipped_reward.append(reward)
    np.testing.assert_array_equal(clipped_obs[0], clipped_obs[1])
    assert clipped_reward[0] == clipped_reward[1]


def test_info_reports_every_term_and_they_sum_to_the_reward(forest_env):
    forest_env.reset(seed=5)
    for _ in range(40):
        _, reward, terminated, truncated, info = forest_env.step(hover_action(forest_env))
        terms = [value for key, value in info.items() if key.startswith("reward/")]
        assert len(terms) == 8
        assert reward == pytest.approx(sum(terms), abs=1e-9)
        if terminated or truncated:
            forest_env.reset()


def test_training_progress_raises_the_speed_limit_of_new_episodes(forest_env):
    env = forest_env.unwrapped
    env.set_training_progress(0.0)
    assert forest_env.reset(seed=1)[1]["speed_limit_mps"] == 5.0
    env.set_training_progress(0.9)
    _, info = forest_env.reset(seed=1)
    assert info["speed_limit_mps"] == env.config.speed_limit_mps(0.9) > 5.0
    env.set_training_progress(0.0)


def _clear_trunk(model, sdf_query):
    """A trunk with 3 m of free flight west of it at 1.5 m height; returns (x, y, radius)."""
    trunks = np.flatnonzero((model.geom_type == mujoco.mjtGeom.mjGEOM_CAPSULE)
                            & (model.geom_bodyid == 0))  # static ones, not the drone's arms
    for geom in trunks:
        x, y, _ = model.geom_pos[geom]
        start = np.array([x - 3.0, y, 1.5])
        line = start + np.linspace(0, 1, 30)[:, None] * np.array([2.0, 0.0, 0.0])
        if sdf_query(line).min() > 0.5 and -25 < x - 3.0 and abs(y) < 15:
            return x, y, model.geom_size[geom][0]
    raise AssertionError("no trunk with a free approach")


def test_scripted_flight_into_a_trunk_crashes_where_the_sdf_says():
    config = default_task_config(d_gp_max_m=100.0, checkpoint_reset_probability=0.0,
                                 randomize_drag=False)
    env = MjQuadEnv(["forest_0"], config)
    env.reset(seed=0)
    x, y, radius = _clear_trunk(env.model, env.world.scene.sdf.query)
    start = np.array([x - 3.0, y, 1.5])
    data, index = env.data, env.physics.index
    data.qpos[index.qpos_slice] = np.concatenate([start, [1.0, 0.0, 0.0, 0.0]])
    data.qvel[index.qvel_slice] = [4.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    mujoco.mj_forward(env.model, data)
    env.runner.state = env.runner.state._replace(prev_position_m=start[None, :].copy())
    clearances = []  # analytic distance from the drone centre to the trunk surface
    for _ in range(200):
        _, reward, terminated, truncated, info = env.step(hover_action(env))
        position = data.qpos[index.qpos_slice][:3]
        clearances.append(np.hypot(position[0] - x, position[1] - y) - radius)
        if terminated or truncated:
            break
    assert terminated and info["collision"] and not truncated
    assert info["reward/collision"] == -150.0
    collision_radius = env.world.platform.collision_radius_m
    # The SDF (0.1 m grid, float16) agrees with the analytic trunk within 2 cm.
    assert clearances[-1] < collision_radius + 0.02
    assert clearances[-2] > collision_radius - 0.02
    assert position[0] < x  # hit from the west side, at the approach height
    assert abs(position[2] - 1.5) < 0.1
    env.close()


def _rollout(step, reset, actions):
    """Observations, rewards and flags of a fixed action sequence with resets on done."""
    records = []
    for action in actions:
        obs, reward, terminated, truncated, _ = step(action)
        records.append((np.asarray(obs).copy(), reward, terminated, truncated))
        if terminated or truncated:
            records.append((reset(), None, None, None))
    return records


def test_batched_env_equals_single_envs_with_the_same_seeds_and_actions():
    num_envs, num_steps = 3, 120
    rng = np.random.default_rng(2)
    hover = 2.0 * 0.85 * 9.81 / 28.0 - 1.0
    actions = np.clip(rng.normal([hover, 0, 0, 0], 0.5, size=(num_steps, num_envs, 4)), -1, 1)
    # A 0.5 s time limit makes every env end (truncate or crash) and autoreset at least twice.
    vector = gymnasium.make_vec("MjQuad-Forest-v0", num_envs=num_envs, time_limit_s=0.5,
                                vectorization_mode="vector_entry_point", nthread=2)
    assert isinstance(vector.unwrapped, MjQuadVectorEnv)
    first_vector, _ = vector.reset(seed=100)
    vector_steps = [vector.step(actions[k]) for k in range(num_steps)]
    single = gymnasium.make("MjQuad-Forest-v0", time_limit_s=0.5).unwrapped
    episodes_ended = 0
    for i in range(num_envs):
        first, _ = single.reset(seed=100 + i)
        np.testing.assert_allclose(first_vector[i], first, rtol=0, atol=1e-6)
        for k in range(num_steps):
            obs, reward, terminated, truncated, _ = single.step(actions[k, i])
            v_obs, v_reward, v_term, v_trunc, v_info = vector_steps[k]
            assert (v_term[i], v_trunc[i]) == (terminated, truncated)
            assert v_reward[i] == pytest.approx(reward, abs=1e-9)
            if terminated or truncated:
                episodes_ended += 1
                np.testing.assert_allclose(v_info["final_obs"][i], obs, atol=1e-6)
                obs, _ = single.reset()  # the vector env reset it in the same step
            np.testing.assert_allclose(v_obs[i], obs, rtol=0, atol=1e-6)
    assert episodes_ended >= 2 * num_envs  # the comparison covered autoresets
    vector.close()
    single.close()


def test_forest_multi_samples_train_tracks_and_eval_tracks_in_eval_mode():
    train = gymnasium.make_vec("MjQuad-ForestMulti-v0", num_envs=40,
                               vectorization_mode="vector_entry_point").unwrapped
    _, info = train.reset(seed=0)
    names = {train.track_names[i] for i in info["track_id"]}
    assert names == {"forest_gen_0", "forest_gen_1", "forest_gen_2", "forest_gen_4", "forest_gen_5"}
    evaluation = gymnasium.make_vec("MjQuad-ForestMulti-v0", num_envs=40, eval_mode=True,
                                    vectorization_mode="vector_entry_point").unwrapped
    _, info = evaluation.reset(seed=0)
    assert {evaluation.track_names[i] for i in info["track_id"]} == {"forest_gen_3", "forest_gen_6"}
    assert not info["from_checkpoint"].any()  # no checkpoint starts in evaluation


def test_sb3_adapter_reports_terminal_observation_and_time_limit():
    vector = MjQuadVectorEnv(["forest_0"], num_envs=2,
                             config=default_task_config(time_limit_s=0.05), nthread=1)
    adapter = SB3VecEnvAdapter(vector)
    adapter.seed(7)
    first = adapter.reset()
    assert first.shape == (2, 34)
    hover = np.tile([2.0 * 0.85 * 9.81 / 28.0 - 1.0, 0, 0, 0], (2, 1))
    for step in range(1, 6):
        obs, rewards, dones, infos = adapter.step(hover)
        assert dones.tolist() == [step == 5] * 2
    for i in range(2):
        assert infos[i]["TimeLimit.truncated"] is True
        assert infos[i]["terminal_observation"].shape == (34,)
        # The returned observation already starts the next episode.
        assert not np.array_equal(infos[i]["terminal_observation"], obs[i])
        assert rewards[i] == pytest.approx(sum(v for k, v in infos[i].items()
                                               if k.startswith("reward/")), abs=1e-4)
    assert adapter.env_method("set_training_progress", 0.9) == [None, None]
    assert adapter.get_attr("track_names") == [("forest_0",)] * 2


RENDER_SCRIPT = textwrap.dedent("""
    import numpy as np
    import gymnasium
    from mjquad.envs import register_envs
    register_envs()
    stats = []
    for camera in ("chase", "onboard"):
        env = gymnasium.make("MjQuad-Forest-v0", render_mode="rgb_array", render_camera=camera,
                             render_width=160, render_height=120)
        env.reset(seed=0)
        frame = env.render()
        stats.append((frame.shape, frame.dtype.name, float(frame.std()), float(frame.mean())))
        env.close()
    print(stats)
""")


def test_rgb_array_render_from_chase_and_onboard_cameras():
    result = subprocess.run([sys.executable, "-c", RENDER_SCRIPT], capture_output=True, text=True,
                            env={**os.environ, "MUJOCO_GL": "egl"}, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    stats = eval(result.stdout.strip().splitlines()[-1])
    for shape, dtype, std, _ in stats:
        assert shape == (120, 160, 3) and dtype == "uint8"
        assert std > 5.0  # an image, not a blank frame
    assert stats[0][3] != stats[1][3]  # the two cameras see different things


@pytest.mark.parametrize("env_id", ["MjQuad-Office-v0", "MjQuad-Racing-v0",
                                    "MjQuad-ObstacleCourse-v0", "MjQuad-ForestMulti-v0"])
def test_other_ids_make_step_and_pass_the_checkers(env_id):
    env = gymnasium.make(env_id)
    observation, info = env.reset(seed=0)
    assert observation.shape == (34,) and np.all(np.isfinite(observation))
    # Depth values lie in [0, max range] and the rotation block is orthonormal.
    assert np.all((observation[18:] >= 0) & (observation[18:] <= 10.0))
    rotation = observation[3:12].reshape(3, 3)
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-5)
    gymnasium_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=False)
    env.close()


def test_sb3_adapter_passes_training_progress_to_the_speed_curriculum():
    """The SB3 trainer raises v_max through env_method, as the schedule of TaskConfig says."""
    venv = SB3VecEnvAdapter(gymnasium.make_vec("MjQuad-Forest-v0", num_envs=2,
                                               vectorization_mode="vector_entry_point"))
    schedule = default_task_config()
    for progress in (0.0, 0.8):
        venv.env_method("set_training_progress", progress)
        venv.seed(0)
        venv.reset()
        venv.step_async(np.zeros((2, 4)))
        _, _, _, infos = venv.step_wait()
        assert [info["speed_limit_mps"] for info in infos] == [schedule.speed_limit_mps(progress)] * 2
    assert schedule.speed_limit_mps(0.8) == 15.0
