"""The trained-policy file format and its NumPy inference.

Both trainers (JAX PPO and SB3 PPO) export a policy to one `.npz` file; `eval`, `render` and `demo`
load it with `Policy.load(path)` and call `policy.act(obs)` without importing any trainer, JAX or
torch. The file holds (format version `FORMAT_VERSION`, 2):

  format_version          ()                int
  activation              ()                str, a key of ACTIVATIONS
  num_layers              ()                int, number of dense layers L (the last one is linear)
  layer_<i>/weight        (in_i, out_i)     float32, x @ weight + bias
  layer_<i>/bias          (out_i,)          float32
  log_std                 (action_size,)    float32, Gaussian exploration noise (unused by act)
  obs_mean, obs_var       (obs_size,)       float32, observation normalization statistics
  obs_epsilon, obs_clip   ()                float32, normalized = clip((obs - mean) / sqrt(var + eps), ±clip)
  action_scale            (action_size,)    float32, action = clip(net(obs), -1, 1) * action_scale
  env_config              ()                str, JSON of every field of the TaskConfig trained
                                            with (mjquad.task.config.task_config_dict), its
                                            training_progress the run's at the export
                                            (mjquad.task.curriculum.training_progress)
  platform_params         ()                str, JSON of every field of the Platform trained with
  metadata                ()                str, JSON: trainer, steps, wall time, command, ...

Format 1 files (the shipped policies/) hold the same fields, but their env config is read only
for the task settings of a fixed list, and their training progress is in the metadata; they
are still read (mjquad.evaluation.pilots restores the task and platform of either format).
This module only reads and writes the JSON: turning it into a TaskConfig and a Platform is the
evaluation layer's, above the task and platform modules.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mjquad.fileio import UnreadableFileError, atomic_write, read_npz

FORMAT_VERSION = 2
READABLE_FORMAT_VERSIONS = (1, 2)


def _relu(x, xp):
    return xp.maximum(x, 0.0)


def _tanh(x, xp):
    return xp.tanh(x)


# Hidden-layer activations by name; each takes (x, xp) so NumPy and JAX share the definition.
ACTIVATIONS = {"relu": _relu, "tanh": _tanh}


class PolicyFormatError(ValueError):
    """A policy file is missing a field, has a wrong shape or an unsupported version."""


def mlp_forward(layers, x, activation: str, xp=np):
    """Dense network: hidden layers with `activation`, a linear last layer.

    layers: sequence of (weight (in, out), bias (out,)) pairs; x: (..., in). Returns (..., out).
    `xp` is numpy or jax.numpy, so trainers and the NumPy policy run the same arithmetic.
    """
    act = ACTIVATIONS[activation]
    for index, (weight, bias) in enumerate(layers):
        x = x @ weight + bias
        if index < len(layers) - 1:
            x = act(x, xp)
    return x


def normalize_obs(obs, mean, var, epsilon, clip, xp=np):
    """Running-statistics observation normalization, identical to SB3's VecNormalize. (..., obs)."""
    return xp.clip((obs - mean) / xp.sqrt(var + epsilon), -clip, clip)


@dataclass
class Policy:
    """A deterministic feed-forward policy: normalized observation -> mean action in [-1, 1] * scale."""

    layers: list  # [(weight (in, out), bias (out,)), ...] float32
    activation: str
    log_std: np.ndarray  # (action_size,)
    obs_mean: np.ndarray  # (obs_size,)
    obs_var: np.ndarray  # (obs_size,)
    obs_epsilon: float = 1e-8
    obs_clip: float = 10.0
    action_scale: np.ndarray | None = None  # (action_size,); None means ones
    env_config: dict = field(default_factory=dict)
    platform_params: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)
    source: str = "<memory>"
    # The format the env config follows (module docstring); a file read keeps its own, so that
    # saving a format-1 policy again does not label its env config as a complete one.
    format_version: int = FORMAT_VERSION

    def __post_init__(self):
        self.layers = [
            (np.ascontiguousarray(w, dtype=np.float32), np.ascontiguousarray(b, dtype=np.float32))
            for w, b in self.layers
        ]
        self.obs_mean = np.asarray(self.obs_mean, dtype=np.float32)
        self.obs_var = np.asarray(self.obs_var, dtype=np.float32)
        self.log_std = np.asarray(self.log_std, dtype=np.float32)
        if self.action_scale is None:
            self.action_scale = np.ones(self.layers[-1][0].shape[1], dtype=np.float32)
        self.action_scale = np.asarray(self.action_scale, dtype=np.float32)
        self._validate()
        # Folding the normalization into constants keeps act() to a handful of NumPy calls.
        self._inv_std = (1.0 / np.sqrt(self.obs_var + np.float32(self.obs_epsilon))).astype(np.float32)
        self._clip = np.float32(self.obs_clip)
        self._activation = ACTIVATIONS[self.activation]

    @property
    def obs_inv_std(self) -> np.ndarray:
        """1 / sqrt(obs_var + obs_epsilon) (obs_size,) float32, as act() multiplies by it."""
        return self._inv_std

    @property
    def obs_size(self) -> int:
        return self.layers[0][0].shape[0]

    @property
    def action_size(self) -> int:
        return self.layers[-1][0].shape[1]

    def _fail(self, field_name: str, message: str):
        raise PolicyFormatError(f"{self.source}: field '{field_name}': {message}")

    def _validate(self):
        if self.activation not in ACTIVATIONS:
            self._fail("activation", f"unknown activation {self.activation!r}, expected one of {sorted(ACTIVATIONS)}")
        if not self.layers:
            self._fail("num_layers", "the policy has no layers")
        for index, (weight, bias) in enumerate(self.layers):
            if weight.ndim != 2:
                self._fail(f"layer_{index}/weight", f"expected a 2-d matrix, got shape {weight.shape}")
            if bias.shape != (weight.shape[1],):
                self._fail(f"layer_{index}/bias", f"shape {bias.shape} does not match weight {weight.shape}")
            if index > 0 and weight.shape[0] != self.layers[index - 1][0].shape[1]:
                self._fail(
                    f"layer_{index}/weight",
                    f"input size {weight.shape[0]} != output size {self.layers[index - 1][0].shape[1]} of layer_{index - 1}",
                )
        for name, value, size in (
            ("obs_mean", self.obs_mean, self.obs_size),
            ("obs_var", self.obs_var, self.obs_size),
            ("log_std", self.log_std, self.action_size),
            ("action_scale", self.action_scale, self.action_size),
        ):
            if value.shape != (size,):
                self._fail(name, f"expected shape ({size},), got {value.shape}")
        if np.any(self.obs_var < 0):
            self._fail("obs_var", f"negative variance {float(self.obs_var.min())}")

    def act(self, obs) -> np.ndarray:
        """Deterministic action (the Gaussian mean) for obs (..., obs_size) -> (..., action_size)."""
        obs = np.asarray(obs, dtype=np.float32)
        if obs.shape[-1:] != (self.obs_size,):
            raise ValueError(f"{self.source}: observation has shape {obs.shape}, expected (..., {self.obs_size})")
        x = np.clip((obs - self.obs_mean) * self._inv_std, -self._clip, self._clip)
        last = len(self.layers) - 1
        for index, (weight, bias) in enumerate(self.layers):
            x = x @ weight + bias
            if index < last:
                x = self._activation(x, np)
        return np.clip(x, -1.0, 1.0) * self.action_scale

    def save(self, path) -> Path:
        """Write the policy atomically (temporary file + rename). Returns the path."""
        arrays = {
            "format_version": np.array(self.format_version),
            "activation": np.array(self.activation),
            "num_layers": np.array(len(self.layers)),
            "log_std": self.log_std,
            "obs_mean": self.obs_mean,
            "obs_var": self.obs_var,
            "obs_epsilon": np.array(self.obs_epsilon, dtype=np.float32),
            "obs_clip": np.array(self.obs_clip, dtype=np.float32),
            "action_scale": self.action_scale,
            "env_config": np.array(json.dumps(self.env_config, sort_keys=True)),
            "platform_params": np.array(json.dumps(self.platform_params, sort_keys=True)),
            "metadata": np.array(json.dumps(self.metadata, sort_keys=True)),
        }
        for index, (weight, bias) in enumerate(self.layers):
            arrays[f"layer_{index}/weight"] = weight
            arrays[f"layer_{index}/bias"] = bias
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_npz_atomic(path, arrays)
        return path

    @classmethod
    def load(cls, path) -> "Policy":
        """Read and validate a policy file written by `save` (either trainer's export)."""
        path = Path(path)
        source = str(path)
        try:
            arrays = read_npz(path, "policy .npz file")
        except FileNotFoundError:
            raise PolicyFormatError(f"{source}: no such policy file") from None
        except (OSError, UnreadableFileError) as error:
            raise PolicyFormatError(str(error)) from None

        def get(name):
            if name not in arrays:
                raise PolicyFormatError(f"{source}: field '{name}' is missing")
            return arrays[name]

        version = int(get("format_version"))
        if version not in READABLE_FORMAT_VERSIONS:
            raise PolicyFormatError(
                f"{source}: field 'format_version': version {version} is not supported (this mjquad reads "
                f"{', '.join(map(str, READABLE_FORMAT_VERSIONS))})"
            )
        num_layers = int(get("num_layers"))
        layers = [(get(f"layer_{i}/weight"), get(f"layer_{i}/bias")) for i in range(num_layers)]

        def get_json(name):
            try:
                return json.loads(str(get(name)))
            except json.JSONDecodeError as error:
                raise PolicyFormatError(f"{source}: field '{name}': invalid JSON ({error})") from None

        return cls(
            layers=layers,
            activation=str(get("activation")),
            log_std=get("log_std"),
            obs_mean=get("obs_mean"),
            obs_var=get("obs_var"),
            obs_epsilon=float(get("obs_epsilon")),
            obs_clip=float(get("obs_clip")),
            action_scale=get("action_scale"),
            env_config=get_json("env_config"),
            platform_params=get_json("platform_params"),
            metadata=get_json("metadata"),
            source=source,
            format_version=version,
        )


def write_npz_atomic(path, arrays: dict) -> None:
    """Write `arrays` as an uncompressed .npz so that `path` is either the old file or the complete new one."""
    with atomic_write(path, "wb") as stream:
        np.savez(stream, **arrays)
