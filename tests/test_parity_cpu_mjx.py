"""CPU (compiled CTBR plugin, float64) vs MJX (JAX twin, float32): one action sequence, the same
observations, reward terms and terminations.

The case: track obstacle_course_2 from its start (no checkpoint resets, nominal drag), a scripted
flight towards the first waypoint at 5 m/s that passes it after ~0.7 s and then keeps climbing
along the same line until it hits an obstacle after ~1.6 s (a collision, not a time-out; the
line leaves the guiding path by 2.5 m, so d_gp_max is raised to 4 m). The actions are computed
once from the CPU observations and replayed open-loop on MJX.

Tolerances: plugin and twin drift apart by < 1 mm over 2 s of aggressive flight
(tests/test_platform_mjx.py); on this 1.6 s flight the float32 MJX state stays within 1e-4 m and
1e-4 m/s of the float64 CPU state. The bounds below are about 10x the worst case measured on this
flight (noted beside each). Reward terms get an absolute bound plus a relative one: the progress
term is a difference of float32 arclengths of ~10 m scaled by c_P.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjquad  # noqa: F401  (loads the CTBR plugin)
from scripted_flight import velocity_action
from mjquad.backends.mjx import make_env as make_mjx_env
from mjquad.envs import make_env as make_cpu_env
from mjquad.quad.params import load_platform
from mjquad.task.reward import REWARD_TERMS

TRACK = "obstacle_course_2"
SCENE = "obstacle_course"
ENV_ID = "MjQuad-ObstacleCourse-v0"
TASK = dict(checkpoint_reset_probability=0.0, randomize_drag=False, d_gp_max_m=4.0)
SPEED_MPS = 5.0
MAX_STEPS = 200
PLATFORM = load_platform()

# Observation slices (depth layout of mjquad.task.observation) and their tolerances.
OBS_TOLERANCE = {
    "velocity_mps": (slice(0, 3), 1e-3),  # measured 1.1e-4
    "rotation": (slice(3, 12), 3e-4),  # measured 2.8e-5
    "waypoint_rel_m": (slice(12, 15), 1e-3),  # measured 8.1e-5
    "visible_point_rel_m": (slice(15, 18), 1e-3),  # measured 6.3e-5
    "depth_m": (slice(18, 34), 1e-2),  # measured 7.6e-4
}
# Per scaled term: |mjx - cpu| <= atol + rtol |cpu|; measured worst: progress 1.0e-3 at 10.7,
# waypoint 5.4e-4 at 85, all others < 1e-4.
REWARD_ATOL = 1e-2
REWARD_RTOL = 1e-3


def scripted_action(obs, direction):
    """Fly along `direction` (unit, world) at SPEED_MPS (tests/scripted_flight.py)."""
    return velocity_action(obs, direction, SPEED_MPS, PLATFORM)


def cpu_rollout():
    """Scripted flight on the CPU env until the episode ends."""
    env = make_cpu_env(SCENE, track=TRACK, **TASK)
    obs, _ = env.reset(seed=0)
    observations, actions, infos, terminated = [obs], [], [], []
    direction = None
    for _ in range(MAX_STEPS):
        if direction is None or not infos or infos[-1]["waypoints_passed"] == 0:
            direction = obs[12:15] / np.linalg.norm(obs[12:15])  # towards the first waypoint
        action = scripted_action(obs, direction)
        obs, _, term, trunc, info = env.step(action)
        actions.append(action)
        observations.append(obs)
        infos.append(info)
        terminated.append(term)
        if term or trunc:
            break
    return np.array(actions), np.array(observations), infos, np.array(terminated)


def mjx_rollout(actions):
    """The same actions on MJX; observations before any auto-reset (info["terminal_obs"])."""
    env = make_mjx_env(ENV_ID, track=TRACK, **TASK)

    @jax.jit
    def run(rng, actions):
        state = env.reset(rng)

        def body(state, action):
            state = env.step(state, action)
            return state, (state.info["terminal_obs"], state.metrics, state.terminated,
                           state.truncated)

        _, outputs = jax.lax.scan(body, state, actions)
        return state.obs, outputs

    first_obs, (obs, metrics, terminated, truncated) = run(jax.random.PRNGKey(0),
                                                           jnp.asarray(actions, jnp.float32))
    return (np.concatenate([np.asarray(first_obs)[None], np.asarray(obs)]),
            jax.tree.map(np.asarray, metrics), np.asarray(terminated) > 0,
            np.asarray(truncated) > 0)


@pytest.fixture(scope="module")
def rollouts():
    actions, cpu_obs, cpu_infos, cpu_terminated = cpu_rollout()
    mjx_obs, mjx_metrics, mjx_terminated, mjx_truncated = mjx_rollout(actions)
    return actions, cpu_obs, cpu_infos, cpu_terminated, mjx_obs, mjx_metrics, mjx_terminated, \
        mjx_truncated


def test_case_passes_a_waypoint_then_collides(rollouts):
    _, _, cpu_infos, cpu_terminated, *_ = rollouts
    passed_at = [t for t, info in enumerate(cpu_infos) if info["waypoint_passed"]]
    assert len(passed_at) == 1 and 50 <= passed_at[0] <= 100  # ~0.7 s
    assert cpu_terminated[-1] and not cpu_terminated[:-1].any()
    assert cpu_infos[-1]["collision"] and 100 <= len(cpu_infos) <= 200  # crash in 1-2 s


def test_observations_agree(rollouts):
    _, cpu_obs, _, _, mjx_obs, *_ = rollouts
    assert mjx_obs.shape == cpu_obs.shape
    for name, (part, tolerance) in OBS_TOLERANCE.items():
        error = np.abs(mjx_obs[:, part] - cpu_obs[:, part]).max()
        assert error < tolerance, f"{name}: max |mjx - cpu| = {error:.3g} >= {tolerance}"


def test_reward_terms_and_terminations_agree(rollouts):
    _, _, cpu_infos, cpu_terminated, _, mjx_metrics, mjx_terminated, mjx_truncated = rollouts
    for name in REWARD_TERMS:
        cpu_term = np.array([info[f"reward/{name}"] for info in cpu_infos])
        excess = np.abs(mjx_metrics[f"reward/{name}"] - cpu_term) - REWARD_RTOL * np.abs(cpu_term)
        assert excess.max() < REWARD_ATOL, f"reward/{name}: off by {excess.max():.3g} beyond rtol"
    for flag in ("waypoint_passed", "collision", "too_far", "out_of_bounds", "success"):
        cpu_flag = np.array([bool(info[flag]) for info in cpu_infos])
        np.testing.assert_array_equal(mjx_metrics[flag] > 0, cpu_flag, err_msg=flag)
    np.testing.assert_array_equal(mjx_terminated, cpu_terminated)
    assert not mjx_truncated.any()
