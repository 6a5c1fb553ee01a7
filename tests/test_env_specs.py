"""The registry of env specs (mjquad.world.specs): every spec makes a working env on both
backends, and the IDs, versions and keywords mean the same everywhere."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mjquad  # noqa: F401  (registers the IDs)
from mjquad.backends import mujoco_cpu
from mjquad.world.specs import SPECS, UnknownEnvIdError, UnknownTrackError, get_spec

# A procedural spec draws this many variants (cached per machine after the first draw).
VARIANTS = dict(num_variants=2)


def _world_keywords(spec):
    return VARIANTS if spec.is_procedural else {}


@pytest.mark.parametrize("env_id", list(SPECS))
def test_every_spec_passes_gymnasiums_check_on_the_cpu(env_id):
    spec = SPECS[env_id]
    env = gymnasium.make(env_id, **_world_keywords(spec))
    assert gymnasium.spec(env_id).entry_point == "mjquad.backends.mujoco_cpu:make_env"
    check_env(env.unwrapped, skip_render_check=True)
    # The version's task semantics reach the env: v1 pays over-speed with the saturating shape.
    assert env.unwrapped.config.over_speed == ("saturating" if spec.version == "v1"
                                               else "exponential")
    env.close()


def _reset_and_step_on_mjx(env_id):
    import jax
    import jax.numpy as jnp

    from mjquad.backends.mjx import make_env

    spec = get_spec(env_id)
    env = make_env(env_id, **_world_keywords(spec))
    progress = 0.3  # v0: 5 m/s until half of training; v1: 10 m/s from 20 %
    state = jax.jit(env.reset)(jax.random.PRNGKey(0), jnp.float32(progress))
    state = jax.jit(env.step)(state, jnp.zeros(4, jnp.float32))
    assert state.obs.shape == env.observation_space.shape
    assert np.all(np.isfinite(np.asarray(state.obs)))
    assert float(state.info["speed_limit_mps"]) == spec.task_config().speed_limit_mps(progress)
    return float(state.info["speed_limit_mps"])


def test_a_v1_spec_resets_and_steps_on_mjx_with_its_own_curriculum():
    # The fast cousin of the slow test over every spec below.
    assert _reset_and_step_on_mjx("MjQuad-Racing-v1") == 10.0


@pytest.mark.slow
@pytest.mark.parametrize("env_id", list(SPECS))
def test_every_spec_resets_and_steps_on_mjx(env_id):
    _reset_and_step_on_mjx(env_id)


def test_both_backends_build_the_same_world_from_a_spec():
    from mjquad.backends.mjx import make_env as make_mjx_env

    spec = get_spec("MjQuad-ForestMulti-v1")
    cpu = mujoco_cpu.make_env(spec, eval_mode=True)
    mjx = make_mjx_env(spec.id, eval_mode=True)
    assert cpu.world.track_names == mjx.world.track_names == tuple(
        f"forest_gen_{i}" for i in range(7))
    np.testing.assert_array_equal(cpu.world.enabled_tracks, mjx.world.enabled_tracks)
    assert cpu.config == mjx.config and cpu.config.eval_mode
    assert spec.evaluation_track() == "forest_gen_3"


def test_spec_errors_name_the_id_and_the_keyword():
    with pytest.raises(UnknownEnvIdError, match=r"'MjQuad-Forest-v9'.*available: MjQuad-Forest-v0"):
        get_spec("MjQuad-Forest-v9")
    with pytest.raises(TypeError, match=r"MjQuad-Office-v0: unknown keyword argument\(s\) "
                                        r"\['max_speed'\]"):
        get_spec("MjQuad-Office-v0").task_config(max_speed=3.0)
    with pytest.raises(ValueError, match="MjQuad-MixedRandom-v1 draws its own tracks"):
        get_spec("MjQuad-MixedRandom-v1").world(track="forest_0")
    with pytest.raises(ValueError, match="MjQuad-Racing-v0 flies fixed tracks; num_variants"):
        get_spec("MjQuad-Racing-v0").world(num_variants=4)
    with pytest.raises(UnknownTrackError, match="field 'scene' = 'forest': a track of another"):
        get_spec("MjQuad-Racing-v0").world(track="forest_0")


def test_making_a_thesis_exact_v0_env_gives_no_advice_to_upgrade():
    import subprocess
    import sys
    import warnings

    from mjquad.envs import UPGRADE_ADVICE

    def upgrade_advice(package_filter: bool) -> list[str]:
        with warnings.catch_warnings(record=True) as caught:
            warnings.resetwarnings()  # no test-runner filters: every warning is recorded...
            warnings.simplefilter("always")
            if package_filter:  # ...but the one the package installs at import
                warnings.filterwarnings("ignore", message=UPGRADE_ADVICE)
            gymnasium.make("MjQuad-Office-v0").close()
        return [str(w.message) for w in caught if "out of date" in str(w.message)]

    assert any("MjQuad-Office-v0" in message for message in upgrade_advice(package_filter=False))
    assert upgrade_advice(package_filter=True) == []
    # The filter installed at import, in a fresh interpreter (pytest drops filters set while it
    # collects): a plain script that makes a -v0 env prints no advice.
    script = ("import warnings, gymnasium, mjquad; warnings.simplefilter('always', append=True); "
              "gymnasium.make('MjQuad-Office-v0').close()")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert "out of date" not in result.stderr
