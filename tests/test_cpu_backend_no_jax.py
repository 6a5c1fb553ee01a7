"""The CPU backend runs without JAX: importing it and flying the procedural worlds on it must
not import jax (a fresh interpreter, so that no other test has imported it already)."""

import os
import subprocess
import sys


_CHECK = """
import sys
import gymnasium as gym
import numpy as np
import mjquad.backends.mujoco_cpu  # noqa: F401
assert 'jax' not in sys.modules, 'import mjquad.backends.mujoco_cpu imported jax'
for env_id in ('MjQuad-ForestRandom-v0', 'MjQuad-MixedRandom-v0'):
    env = gym.make(env_id, num_variants=4)
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(4, dtype=np.float32))
    env.close()
    assert 'jax' not in sys.modules, f'building and stepping {env_id} imported jax'
print('no jax')
"""


def test_cpu_backend_does_not_import_jax():
    result = subprocess.run([sys.executable, "-W", "ignore", "-c", _CHECK], capture_output=True,
                            text=True, env=dict(os.environ), timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.strip().endswith("no jax")
