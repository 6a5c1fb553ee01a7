"""Stable-Baselines3 PPO with the thesis's settings (Table 5.2) on any SB3 VecEnv, its atomic
checkpoints, and export to the mjquad policy file format.

The CPU batched env comes through its SB3 adapter (mjquad.backends.sb3_vec); any VecEnv that
puts "terminal_observation" and "TimeLimit.truncated" in its infos gets bootstrapping at truncation.
"""

from __future__ import annotations

import json
import math
import pickle
import re
import shutil
import time
import zipfile
from dataclasses import MISSING, asdict, dataclass, fields
from pathlib import Path
from typing import Callable

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize
from torch import nn

from mjquad.fileio import atomic_write, atomic_write_text
from mjquad.policy import Policy
from mjquad_train.checkpoint import CheckpointError
from mjquad_train.speed_gate import GATE_FILE

ACTIVATION_MODULES = {"relu": nn.ReLU, "tanh": nn.Tanh}
# Metrics reported at the last step of an episode rather than summed over it.
FINAL_VALUE_METRICS = ("success", "speed", "waypoints")
# SB3's update statistics under the JAX trainer's names, so both runs log the same scalars.
# SB3 records the entropy term of the loss, which is minus the mean entropy.
UPDATE_STATISTICS = {"train/policy_gradient_loss": ("loss/policy", 1.0), "train/value_loss": ("loss/value", 1.0),
                     "train/entropy_loss": ("loss/entropy", -1.0), "train/approx_kl": ("loss/approx_kl", 1.0),
                     "train/clip_fraction": ("loss/clip_fraction", 1.0)}


@dataclass
class SB3Config:
    """Hyperparameters of SB3 PPO (Table 5.2: 25,000 samples per update from 100 envs)."""

    total_timesteps: int = 600_000_000
    """environment steps of the whole run, all environments together"""
    n_envs: int = 100
    """parallel environments"""
    n_steps: int = 250
    """rollout length per environment; n_steps * n_envs samples per update"""
    batch_size: int = 5000
    """minibatch size (the thesis does not give it; 5 minibatches per epoch)"""
    n_epochs: int = 10
    """passes over each rollout (SB3's default)"""
    gamma: float = 0.99
    """discount factor"""
    gae_lambda: float = 0.95
    """GAE lambda"""
    clip_range: float = 0.2
    """PPO ratio clipping range"""
    ent_coef: float = 0.0
    """entropy bonus coefficient"""
    vf_coef: float = 0.5
    """value loss coefficient"""
    max_grad_norm: float = 0.5
    """global gradient norm clipping"""
    learning_rate_start: float = 5e-4
    """learning rate at the start (decays linearly)"""
    learning_rate_end: float = 3e-5
    """learning rate at the end"""
    policy_hidden: tuple = (256, 256, 128)
    """hidden layer sizes of the policy MLP"""
    value_hidden: tuple = (512, 512, 256)
    """hidden layer sizes of the value MLP"""
    activation: str = "relu"
    """hidden activation: relu or tanh"""
    init_log_std: float = 0.0
    """initial log standard deviation of the Gaussian policy"""
    normalize_obs: bool = True
    """wrap the env in VecNormalize (observations only); its statistics go into the policy file"""
    obs_clip: float = 10.0
    """clip normalized observations to +-obs_clip"""
    device: str = "cpu"
    """torch device"""
    seed: int = 0
    """random seed"""
    speed_gate_success: float = 0.0
    """success-gated speed curriculum (mjquad_train.speed_gate, ours): a stage of the speed limit
    that the steps call for waits until this fraction of the training episodes of the last
    speed_gate_window updates at the current stage succeeded; 0: off, the steps alone decide"""
    speed_gate_window: int = 8
    """updates of the speed gate's success window (each n_steps * n_envs env steps)"""
    speed_gate_fallback: float = 0.0
    """with the gate on: a stage whose window succeeded less than this fraction is left for the
    one below, which stays the run's top stage; 0: off, a stage once reached is kept"""

    def __post_init__(self):
        self.policy_hidden = tuple(int(size) for size in self.policy_hidden)
        self.value_hidden = tuple(int(size) for size in self.value_hidden)
        if self.activation not in ACTIVATION_MODULES:
            raise ValueError(f"SB3Config field 'activation' = {self.activation!r} must be one of {sorted(ACTIVATION_MODULES)}")
        for name in ("n_envs", "n_steps", "batch_size", "n_epochs"):
            if getattr(self, name) < 1:
                raise ValueError(f"SB3Config field '{name}' = {getattr(self, name)!r} must be at least 1")
        if self.total_timesteps < self.n_steps * self.n_envs:
            raise ValueError(
                f"SB3Config field 'total_timesteps' = {self.total_timesteps} is less than one update: "
                f"the minimum is n_steps * n_envs = {self.n_steps * self.n_envs}"
            )
        if not 0.0 <= self.speed_gate_success <= 1.0:
            raise ValueError(f"SB3Config field 'speed_gate_success' = {self.speed_gate_success!r} must be in [0, 1] (0: off)")
        if self.speed_gate_window < 1:
            raise ValueError(f"SB3Config field 'speed_gate_window' = {self.speed_gate_window!r} must be at least 1")
        if self.speed_gate_fallback and not 0.0 < self.speed_gate_fallback < self.speed_gate_success:
            raise ValueError(f"SB3Config field 'speed_gate_fallback' = {self.speed_gate_fallback!r} must be in "
                             f"(0, speed_gate_success = {self.speed_gate_success!r}) (0: off)")
        if (self.n_steps * self.n_envs) % self.batch_size != 0:
            raise ValueError(
                f"SB3Config field 'batch_size' = {self.batch_size} must divide n_steps * n_envs = {self.n_steps * self.n_envs}"
            )


def linear_schedule(start: float, end: float) -> Callable[[float], float]:
    """SB3 schedule: progress_remaining goes 1 -> 0 over the run.

    Clamped to [0, 1]: SB3 computes it before each rollout, and the last rollout of a total that is
    not a multiple of one update starts past the end (a negative progress_remaining, which
    unclamped gave a rate below `end`, and below zero for a total under one update).
    """
    return lambda progress_remaining: end + (start - end) * min(max(progress_remaining, 0.0), 1.0)


def wrap_env(venv: VecEnv, config: SB3Config) -> VecEnv:
    """Add episode statistics (VecMonitor) and, if configured, observation normalization."""
    venv = VecMonitor(venv)
    if config.normalize_obs:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=config.obs_clip, gamma=config.gamma)
    return venv


def make_sb3_ppo(venv: VecEnv, config: SB3Config) -> PPO:
    """An SB3 PPO model on `venv` (already wrapped by wrap_env)."""
    if venv.num_envs != config.n_envs:
        raise ValueError(f"SB3Config field 'n_envs' = {config.n_envs} but the VecEnv has {venv.num_envs} envs")
    return PPO(
        "MlpPolicy",
        venv,
        learning_rate=linear_schedule(config.learning_rate_start, config.learning_rate_end),
        n_steps=config.n_steps,
        batch_size=config.batch_size,
        n_epochs=config.n_epochs,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        clip_range=config.clip_range,
        ent_coef=config.ent_coef,
        vf_coef=config.vf_coef,
        max_grad_norm=config.max_grad_norm,
        policy_kwargs={
            "net_arch": {"pi": list(config.policy_hidden), "vf": list(config.value_hidden)},
            "activation_fn": ACTIVATION_MODULES[config.activation],
            "log_std_init": config.init_log_std,
        },
        seed=config.seed,
        device=config.device,
        verbose=0,
    )


def _find_vec_normalize(venv) -> VecNormalize | None:
    while venv is not None:
        if isinstance(venv, VecNormalize):
            return venv
        venv = getattr(venv, "venv", None)
    return None


def export_sb3_policy(model: PPO, env_config=None, platform_params=None, metadata=None) -> Policy:
    """The NumPy policy of an SB3 model: its policy MLP and action layer, plus VecNormalize statistics."""
    linear_layers = [module for module in model.policy.mlp_extractor.policy_net if isinstance(module, nn.Linear)]
    linear_layers.append(model.policy.action_net)
    # torch stores (out, in); the policy file stores x @ weight with weight (in, out).
    layers = [(layer.weight.detach().cpu().numpy().T, layer.bias.detach().cpu().numpy()) for layer in linear_layers]
    activation = next(name for name, module in ACTIVATION_MODULES.items() if model.policy.activation_fn is module)
    obs_size = layers[0][0].shape[0]
    normalizer = _find_vec_normalize(model.get_env())
    if normalizer is not None and normalizer.norm_obs:
        mean, var = normalizer.obs_rms.mean, normalizer.obs_rms.var
        epsilon, clip = normalizer.epsilon, normalizer.clip_obs
    else:
        mean, var, epsilon, clip = np.zeros(obs_size), np.ones(obs_size), 0.0, math.inf
    return Policy(
        layers=layers,
        activation=activation,
        log_std=model.policy.log_std.detach().cpu().numpy(),
        obs_mean=mean,
        obs_var=var,
        obs_epsilon=epsilon,
        obs_clip=clip,
        env_config=env_config or {},
        platform_params=platform_params or {},
        metadata={"trainer": "sb3_ppo", "env_steps": int(model.num_timesteps), **(metadata or {})},
    )


# ----- checkpoints -----
MODEL_FILE = "sb3_model.zip"
NORMALIZER_FILE = "sb3_vecnormalize.pkl"
CONFIG_FILE = "sb3_config.json"
_FOLDER_NAME = re.compile(r"^sb3_(\d+)$")


def save_sb3_checkpoint(folder, model: PPO, config: SB3Config, gate=None) -> Path:
    """Model (with optimizer), VecNormalize statistics, config and the speed gate (a
    SuccessGatedCurriculum, or None), each file written atomically."""
    folder = Path(folder)
    if gate is not None:
        folder.mkdir(parents=True, exist_ok=True)
        gate.save(folder / GATE_FILE)
    normalizer = _find_vec_normalize(model.get_env())
    if normalizer is not None:
        with atomic_write(folder / NORMALIZER_FILE, "wb") as stream:
            pickle.dump(normalizer, stream)  # what VecNormalize.save writes, through the atomic writer
    atomic_write_text(folder / CONFIG_FILE, json.dumps(asdict(config), sort_keys=True))
    with atomic_write(folder / MODEL_FILE, "wb") as stream:  # last: its presence marks a complete checkpoint
        model.save(stream)
    return folder / MODEL_FILE


def load_sb3_checkpoint(folder, venv: VecEnv, config: SB3Config) -> PPO:
    """Continue from save_sb3_checkpoint's folder on a fresh (unwrapped) venv. Raises CheckpointError."""
    folder = Path(folder)
    model_path = folder / MODEL_FILE
    config_path = folder / CONFIG_FILE
    if not model_path.exists():
        raise CheckpointError(f"{model_path}: checkpoint file not found")
    if not zipfile.is_zipfile(model_path):  # SB3's own message repeats the path
        size = model_path.stat().st_size
        raise CheckpointError(f"{model_path}: not a readable SB3 checkpoint .zip file: "
                              + ("the file is empty" if size == 0 else f"not a zip archive ({size} bytes)"))
    try:
        stored = json.loads(config_path.read_text())
    except (OSError, ValueError) as error:
        raise CheckpointError(f"{config_path}: checkpoint config is missing or corrupt ({error})") from None
    current = json.loads(json.dumps(asdict(config)))
    # A field added after the checkpoint was written had its default value then.
    defaults = json.loads(json.dumps({f.name: f.default for f in fields(SB3Config) if f.default is not MISSING}))
    stored = {**defaults, **stored}
    for field in sorted(set(stored) | set(current)):
        if field != "total_timesteps" and stored.get(field) != current.get(field):
            raise CheckpointError(
                f"{config_path}: field 'config.{field}' = {stored.get(field)!r} does not match this run ({current.get(field)!r})"
            )
    venv = VecMonitor(venv)
    if config.normalize_obs:
        try:
            venv = VecNormalize.load(str(folder / NORMALIZER_FILE), venv)
        except Exception as error:
            raise CheckpointError(f"{folder / NORMALIZER_FILE}: cannot load normalizer ({error})") from None
    try:
        model = PPO.load(str(model_path), env=venv, device=config.device)
    except Exception as error:  # corrupt zip, or spaces that differ from the env's
        raise CheckpointError(f"{model_path}: cannot load checkpoint ({type(error).__name__}: {error})") from None
    return model


class SB3CheckpointFolder:
    """Numbered SB3 checkpoints sb3_<env steps>/ in one folder, keeping the newest `keep`, so a
    damaged newest checkpoint still leaves an older one to resume from."""

    def __init__(self, folder, keep: int = 2):
        self.folder = Path(folder)
        self.keep = keep

    def all(self) -> list[Path]:
        """Checkpoint folders, oldest first."""
        if not self.folder.is_dir():
            return []
        found = [(int(m.group(1)), p) for p in self.folder.iterdir() if (m := _FOLDER_NAME.match(p.name))]
        return [p for _, p in sorted(found)]

    def folder_of(self, env_steps: int) -> Path:
        """The checkpoint folder of `env_steps`."""
        return self.folder / f"sb3_{int(env_steps):012d}"

    def save(self, model: PPO, config: SB3Config, gate=None) -> Path:
        path = save_sb3_checkpoint(self.folder_of(model.num_timesteps), model, config, gate)
        for old in self.all()[: -self.keep]:
            shutil.rmtree(old, ignore_errors=True)
        return path


class EpisodeLogCallback(BaseCallback):
    """Collects finished-episode statistics and calls on_update(env_steps, scalars) after every
    rollout; saves a checkpoint every `checkpoint_every_steps` env steps; ends training at the
    next env step once `should_stop()` is true (a signal arrived)."""

    def __init__(self, on_update: Callable[[int, dict], None] | None, checkpoint: Callable[[PPO], None] | None,
                 checkpoint_every_steps: int, should_stop: Callable[[], bool] | None = None):
        super().__init__()
        self.should_stop = should_stop
        self.on_update = on_update
        self.checkpoint = checkpoint
        self.checkpoint_every_steps = checkpoint_every_steps
        self._last_checkpoint_steps = 0
        self._sums = None
        self._finished = {}
        self._count = 0
        self._clock = time.perf_counter()
        self._clock_steps = 0

    def _on_training_start(self) -> None:
        self._last_checkpoint_steps = self.num_timesteps
        self._clock_steps = self.num_timesteps

    def _on_step(self) -> bool:
        infos, dones = self.locals["infos"], self.locals["dones"]
        if self._sums is None:
            self._sums = [dict() for _ in infos]
        for index, (info, done) in enumerate(zip(infos, dones)):
            sums = self._sums[index]
            for name, value in info.items():
                if name.startswith("reward/"):
                    sums[name] = sums.get(name, 0.0) + float(value)
            if done:
                episode = info.get("episode", {})
                finished = {"episode/return": episode.get("r", np.nan), "episode/length": episode.get("l", np.nan)}
                finished.update({f"episode/{name}": value for name, value in sums.items()})
                finished.update({f"episode/{name}": float(info[name]) for name in FINAL_VALUE_METRICS if name in info})
                for name, value in finished.items():
                    self._finished[name] = self._finished.get(name, 0.0) + float(value)
                self._count += 1
                self._sums[index] = {}
        return not (self.should_stop is not None and self.should_stop())

    def _on_rollout_end(self) -> None:
        now = time.perf_counter()
        scalars = {"episode/count": float(self._count)}
        scalars.update({name: total / self._count for name, total in self._finished.items()} if self._count else {})
        scalars["steps_per_s"] = (self.num_timesteps - self._clock_steps) / max(now - self._clock, 1e-9)
        scalars["learning_rate"] = float(self.model.lr_schedule(self.model._current_progress_remaining))
        # SB3 writes out and clears the previous update's statistics after this callback.
        recorded = self.model.logger.name_to_value
        scalars.update({name: sign * float(recorded[key]) for key, (name, sign) in UPDATE_STATISTICS.items()
                        if key in recorded})
        self._clock, self._clock_steps = now, self.num_timesteps
        self._finished, self._count = {}, 0
        if self.on_update is not None:
            self.on_update(self.num_timesteps, scalars)
        if self.checkpoint is not None and self.num_timesteps - self._last_checkpoint_steps >= self.checkpoint_every_steps:
            self.checkpoint(self.model)
            self._last_checkpoint_steps = self.num_timesteps


def train_sb3(model: PPO, config: SB3Config, on_update=None, checkpoint=None, checkpoint_every_steps: int = 10**7,
              should_stop=None) -> PPO:
    """Learn until model.num_timesteps reaches config.total_timesteps (continues a loaded model)
    or `should_stop()` turns true."""
    remaining = config.total_timesteps - model.num_timesteps
    if remaining > 0:
        callback = EpisodeLogCallback(on_update, checkpoint, checkpoint_every_steps, should_stop)
        # Our callback writes the logs; SB3's default logger would leave an empty folder in the
        # system's temporary directory on every call.
        model.set_logger(Logger(folder=None, output_formats=[]))
        model.learn(remaining, callback=callback, reset_num_timesteps=model.num_timesteps == 0)
    return model
