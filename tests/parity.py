"""CPU (float64) vs MJX (float32) parity for tests: a scripted flight on a CPU env, the same
actions replayed open-loop on MJX, and the checks that both agree.

The tolerances are about 10x the worst cases measured on the parity flights of
tests/test_parity_cpu_mjx.py and tests/test_forest_random.py (each quotes its own).
"""

import jax
import jax.numpy as jnp
import numpy as np

from scripted_flight import velocity_action
from mjquad.task.reward import REWARD_TERMS

# Observation slices (depth layout of mjquad.task.observation) and their bounds.
OBS_TOLERANCE = {
    "velocity_mps": (slice(0, 3), 1e-3),
    "rotation": (slice(3, 12), 3e-4),
    "waypoint_rel_m": (slice(12, 15), 1e-3),
    "visible_point_rel_m": (slice(15, 18), 1e-3),
    "depth_m": (slice(18, 34), 1e-2),
}
# Per scaled reward term: |mjx - cpu| <= REWARD_ATOL + REWARD_RTOL |cpu|. The progress term is a
# difference of float32 arclengths of ~10 m scaled by c_P.
REWARD_ATOL = 1e-2
REWARD_RTOL = 1e-3
FLAGS = ("waypoint_passed", "collision", "too_far", "out_of_bounds", "success")


def fly_through_first_waypoint(env, speed_mps: float, platform, max_steps: int, on_step=None):
    """Reset the CPU env (seed 0) and fly at speed_mps towards the first waypoint, then straight
    on, until the episode ends or max_steps. on_step(env), if given, runs after the reset and
    after every step (to record more of the state).
    Returns dict(actions (T, 4), obs (T + 1, n), infos [T], terminated (T,))."""
    obs, _ = env.reset(seed=0)
    if on_step is not None:
        on_step(env)
    observations, actions, infos, terminated = [obs], [], [], []
    direction = None
    for _ in range(max_steps):
        if direction is None or infos[-1]["waypoints_passed"] == 0:
            direction = obs[12:15] / np.linalg.norm(obs[12:15])  # towards the first waypoint
        action = velocity_action(obs, direction, speed_mps, platform)
        obs, _, term, trunc, info = env.step(action)
        if on_step is not None:
            on_step(env)
        actions.append(action)
        observations.append(obs)
        infos.append(info)
        terminated.append(term)
        if term or trunc:
            break
    return dict(actions=np.array(actions), obs=np.array(observations), infos=infos,
                terminated=np.array(terminated))


def replay_on_mjx(env, actions, variant=None):
    """The actions (T, 4) on the MJX env from env.reset(PRNGKey(0), variant); observations
    before any auto-reset (info["terminal_obs"]).
    Returns dict(obs (T + 1, n), metrics {name: (T,)}, terminated (T,), truncated (T,))."""

    @jax.jit
    def run(rng, actions):
        state = env.reset(rng) if variant is None else env.reset(rng, variant=variant)

        def body(state, action):
            state = env.step(state, action)
            return state, (state.info["terminal_obs"], state.metrics, state.terminated,
                           state.truncated)

        return state.obs, jax.lax.scan(body, state, actions)[1]

    first_obs, (obs, metrics, terminated, truncated) = run(jax.random.PRNGKey(0),
                                                           jnp.asarray(actions, jnp.float32))
    return dict(obs=np.concatenate([np.asarray(first_obs)[None], np.asarray(obs)]),
                metrics=jax.tree.map(np.asarray, metrics), terminated=np.asarray(terminated) > 0,
                truncated=np.asarray(truncated) > 0)


def assert_observations_agree(mjx_obs, cpu_obs, label: str = ""):
    """Every observation part within its OBS_TOLERANCE bound, at every step."""
    assert mjx_obs.shape == cpu_obs.shape
    for name, (part, tolerance) in OBS_TOLERANCE.items():
        error = np.abs(mjx_obs[..., part] - cpu_obs[..., part]).max()
        assert error < tolerance, f"{label}{name}: max |mjx - cpu| = {error:.3g} >= {tolerance}"


def assert_steps_agree(cpu_infos, cpu_terminated, mjx_replay):
    """Scaled reward terms within bounds, the same termination flags at every step, and the
    episode ends on the same step without truncation."""
    metrics = mjx_replay["metrics"]
    for name in REWARD_TERMS:
        cpu_term = np.array([info[f"reward/{name}"] for info in cpu_infos])
        excess = np.abs(metrics[f"reward/{name}"] - cpu_term) - REWARD_RTOL * np.abs(cpu_term)
        assert excess.max() < REWARD_ATOL, f"reward/{name}: off by {excess.max():.3g} beyond rtol"
    for flag in FLAGS:
        cpu_flag = np.array([bool(info[flag]) for info in cpu_infos])
        np.testing.assert_array_equal(metrics[flag] > 0, cpu_flag, err_msg=flag)
    np.testing.assert_array_equal(mjx_replay["terminated"], cpu_terminated)
    assert not mjx_replay["truncated"].any()
