"""ONNX export: the graph run by ONNX Runtime equals the NumPy inference of mjquad.policy."""

import gymnasium
import numpy as np
import pytest

import mjquad  # noqa: F401  (registers the IDs)
from mjquad.cli import main
from mjquad.paths import policies_dir
from mjquad.policy import Policy

ort = pytest.importorskip("onnxruntime")


def _session(path):
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


def _recorded_observations(policy: Policy, count: int) -> np.ndarray:
    """`count` observations of the policy flying forest_0 (resets after each episode)."""
    env = gymnasium.make("MjQuad-Forest-v0", eval_mode=True)
    observations = []
    obs, _ = env.reset(seed=0)
    while len(observations) < count:
        observations.append(obs)
        obs, _, terminated, truncated, _ = env.step(policy.act(obs))
        if terminated or truncated:
            obs, _ = env.reset()
    env.close()
    return np.stack(observations)


def test_onnx_policy_matches_numpy_inference_on_a_recorded_flight(tmp_path):
    source = policies_dir() / "forest_0.npz"
    policy = Policy.load(source)
    onnx_path = tmp_path / "forest_0.onnx"
    assert main(["export", "--onnx", str(source), "-o", str(onnx_path)]) == 0
    observations = _recorded_observations(policy, 1000)
    assert observations.shape == (1000, 34)
    expected = policy.act(observations)
    session = _session(onnx_path)
    (batched,) = session.run(["action"], {"obs": observations})
    assert batched.shape == (1000, 4) and batched.dtype == np.float32
    assert np.max(np.abs(batched - expected)) < 1e-5
    # One observation at a time, as a control loop calls it.
    single = np.concatenate([session.run(["action"], {"obs": row[None]})[0] for row in observations[:50]])
    assert np.max(np.abs(single - expected[:50])) < 1e-5
    # The flight saturates the actions, so the output clip is part of what was compared.
    assert np.mean(np.abs(expected) == 1.0) > 0.01


def test_onnx_graph_applies_observation_clip_tanh_and_action_scale(tmp_path):
    rng = np.random.default_rng(0)
    sizes = (6, 16, 16, 3)
    layers = [(rng.normal(size=(a, b)) * 2.0, rng.normal(size=b)) for a, b in zip(sizes[:-1], sizes[1:])]
    policy = Policy(layers=layers, activation="tanh", log_std=np.zeros(3),
                    obs_mean=rng.normal(size=6), obs_var=rng.uniform(0.01, 0.1, 6), obs_clip=2.0,
                    action_scale=np.array([0.5, 2.0, 3.0]))
    path = policy.save(tmp_path / "tanh.npz")
    assert main(["export", "--onnx", str(path)]) == 0  # default output: beside the policy
    observations = rng.normal(scale=3.0, size=(500, 6)).astype(np.float32)
    normalized = (observations - policy.obs_mean) * policy.obs_inv_std
    assert np.mean(np.abs(normalized) > 2.0) > 0.5  # the observation clip is exercised
    (actions,) = _session(tmp_path / "tanh.onnx").run(["action"], {"obs": observations})
    expected = policy.act(observations)
    # ONNX Runtime's tanh differs from NumPy's by float32 rounding: compare in units of the
    # action scale (the network's own output range).
    assert np.max(np.abs(actions - expected) / policy.action_scale) < 1e-5
    # Saturated outputs read exactly +-action_scale.
    np.testing.assert_array_equal(np.abs(actions).max(axis=0), [0.5, 2.0, 3.0])


def test_export_of_a_missing_file_names_it(tmp_path, capsys):
    assert main(["export", "--onnx", str(tmp_path / "nothere.npz"), "-o", str(tmp_path / "x.onnx")]) == 2
    error = capsys.readouterr().err
    assert error.startswith("mjquad export: ") and "nothere.npz: no such policy file" in error
    assert error.count("\n") == 1
    assert not (tmp_path / "x.onnx").exists()
