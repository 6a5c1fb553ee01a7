"""CPU (compiled CTBR plugin, float64) vs MJX (JAX twin, float32): one action sequence, the same
observations, reward terms and terminations.

The case: track obstacle_course_2 from its start (no checkpoint resets, nominal drag), a scripted
flight towards the first waypoint at 5 m/s that passes it after ~0.7 s and then keeps climbing
along the same line until it hits an obstacle after ~1.6 s (a collision, not a time-out; the
line leaves the guiding path by 2.5 m, so d_gp_max is raised to 4 m). The actions are computed
once from the CPU observations and replayed open-loop on MJX (tests/parity.py).

Tolerances (tests/parity.py): plugin and twin drift apart by < 1 mm over 2 s of aggressive flight
(tests/test_platform_mjx.py); on this 1.6 s flight the float32 MJX state stays within 1e-4 m and
1e-4 m/s of the float64 CPU state. Worst cases measured on this flight: velocity 1.1e-4,
rotation 2.8e-5, waypoint 8.1e-5, visible point 6.3e-5, depth 7.6e-4; reward terms: progress
1.0e-3 at 10.7, waypoint 5.4e-4 at 85, all others < 1e-4.
"""

import pytest

import mjquad  # noqa: F401  (loads the CTBR plugin)
from parity import assert_observations_agree, assert_steps_agree, fly_through_first_waypoint, \
    replay_on_mjx
from mjquad.backends.mjx import make_env as make_mjx_env
from mjquad.backends.mujoco_cpu import make_env as make_cpu_env
from mjquad.quad.params import load_platform

TRACK = "obstacle_course_2"
ENV_ID = "MjQuad-ObstacleCourse-v0"
TASK = dict(checkpoint_reset_probability=0.0, randomize_drag=False, d_gp_max_m=4.0)
SPEED_MPS = 5.0
MAX_STEPS = 200


@pytest.fixture(scope="module")
def rollouts():
    cpu = fly_through_first_waypoint(make_cpu_env(ENV_ID, track=TRACK, **TASK), SPEED_MPS,
                                     load_platform(), MAX_STEPS)
    return cpu, replay_on_mjx(make_mjx_env(ENV_ID, track=TRACK, **TASK), cpu["actions"])


def test_case_passes_a_waypoint_then_collides(rollouts):
    cpu, _ = rollouts
    cpu_infos, cpu_terminated = cpu["infos"], cpu["terminated"]
    passed_at = [t for t, info in enumerate(cpu_infos) if info["waypoint_passed"]]
    assert len(passed_at) == 1 and 50 <= passed_at[0] <= 100  # ~0.7 s
    assert cpu_terminated[-1] and not cpu_terminated[:-1].any()
    assert cpu_infos[-1]["collision"] and 100 <= len(cpu_infos) <= 200  # crash in 1-2 s


def test_observations_agree(rollouts):
    cpu, mjx = rollouts
    assert_observations_agree(mjx["obs"], cpu["obs"])


def test_reward_terms_and_terminations_agree(rollouts):
    cpu, mjx = rollouts
    assert_steps_agree(cpu["infos"], cpu["terminated"], mjx)
