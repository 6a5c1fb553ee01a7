"""PPO in JAX for functional (MJX) environments: rollout, GAE, epochs and minibatches as nested
lax.scans, K updates per jitted call, nothing leaving the device in between.

The environment protocol: `env.observation_size`, `env.action_size` (actions in [-1, 1]),
`env.reset(rng) -> State`, `env.step(State, action) -> State` for one environment (the trainer
vmaps), where State has `obs (obs_size,)`, `reward ()`, `terminated ()`, `truncated ()`,
`metrics {name: ()}` and `info` with `terminal_obs (obs_size,)` (the last observation of an episode
that just ended; the env auto-resets) and optionally `train_progress ()` (overwritten here).

Data parallelism: every leaf of the train state carries a leading shard axis S. One update is written
for one shard and all-reduces through the named axis "data" (gradients, normalizer moments, advantage
statistics, logged metrics). It runs either as `vmap(axis_name="data")` on one device (S shards
emulated) or under `shard_map` over a mesh of S devices (one shard each, any number of hosts after
`jax.distributed.initialize()`); both give the same numbers for the same seed and global batch.

Independent runs: with num_runs R > 1 every leaf carries a run axis after the shard axis, (S, R, ...),
and the per-shard functions are vmapped over it without any collective: R separate PPO runs (own
parameters, optimizer, normalizer and environments) share one compiled program and the device.
Run r's environments are reset with `env.reset(rng, variant=r)` (for MjxQuadEnv: they fly track r
of the bank), so e.g. one minimum-time policy per track of a scene trains in one program. Step
counts (num_envs, total_timesteps) are those of one run.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.sharding import Mesh, PartitionSpec

from mjquad.policy import Policy, normalize_obs
from mjquad.task.curriculum import training_progress
from mjquad_train import networks
from mjquad_train.gae import bootstrap_values, compute_gae
from mjquad_train.normalizer import RunningStats, init_stats, merge_moments, update_stats
from mjquad_train.speed_gate import gate_update, gated_progress, initial_gate

AXIS = "data"  # name of the data-parallel axis (vmap or mesh)


@dataclass
class PPOConfig:
    """Hyperparameters of JAX PPO (network sizes and learning rate from the thesis, Table 5.2)."""

    total_timesteps: int = 600_000_000
    """environment steps of the whole run, all environments together"""
    num_envs: int = 8192
    """parallel environments in total (split evenly over the data-parallel shards)"""
    num_steps: int = 32
    """rollout length per environment between two updates"""
    update_epochs: int = 4
    """passes over each rollout"""
    num_minibatches: int = 16
    """minibatches per epoch (global; each shard takes its part of every minibatch)"""
    gamma: float = 0.99
    """discount factor"""
    gae_lambda: float = 0.95
    """GAE lambda"""
    clip_coef: float = 0.2
    """PPO ratio clipping range"""
    clip_value_loss: bool = False
    """clip the value update to clip_coef around the rollout's value prediction"""
    reward_scale: float = 1.0
    """factor on the rewards the value function and advantages see (returns of thousands, as
    Table 5.1's coefficients give, make the value loss dominate the clipped gradient)"""
    ent_coef: float = 0.0
    """entropy bonus coefficient"""
    vf_coef: float = 0.5
    """value loss coefficient"""
    max_grad_norm: float = 0.5
    """global gradient norm clipping"""
    learning_rate_start: float = 5e-4
    """learning rate at the first update (decays linearly)"""
    learning_rate_end: float = 3e-5
    """learning rate at the last update"""
    policy_hidden: tuple = (256, 256, 128)
    """hidden layer sizes of the policy MLP"""
    value_hidden: tuple = (512, 512, 256)
    """hidden layer sizes of the value MLP"""
    activation: str = "relu"
    """hidden activation: relu or tanh"""
    init_log_std: float = 0.0
    """initial log standard deviation of the Gaussian policy (state independent)"""
    policy_std_min: float = 0.0
    """floor of the policy's standard deviation (0: none, as in the thesis); the log std is
    projected back onto it after every gradient step. Without one, the std collapses to
    0.006-0.1 in the 5 m/s stage and PPO's clipped ratio, which bounds each update's change
    of the mean to a fraction of the std, cannot move the policy to the later, higher speed
    limits (README, "Speed")"""
    normalize_obs: bool = True
    """normalize observations with running mean/variance"""
    obs_clip: float = 10.0
    """clip normalized observations to +-obs_clip"""
    obs_epsilon: float = 1e-8
    """added to the variance before the square root"""
    normalize_advantages: bool = True
    """standardize advantages per minibatch"""
    num_shards: int = 1
    """data-parallel shards; with devices, one per device"""
    num_runs: int = 1
    """independent runs trained side by side in one program, run r on env variant r (see the module
    docs); num_envs and total_timesteps are per run"""
    updates_per_chunk: int = 10
    """updates per jitted call; logging and checkpoints happen between calls"""
    speed_gate_success: float = 0.0
    """success-gated speed curriculum (mjquad_train.speed_gate, ours, as in the SB3 trainer): a
    stage of the speed limit starts only once the training episodes of the last
    speed_gate_window updates at the current stage succeeded this often; 0: off, the steps alone
    decide. Each run of a population has its own gate"""
    speed_gate_window: int = 8
    """updates in the gate's success window"""
    speed_gate_fallback: float = 0.0
    """with the gate: a stage whose full window succeeded less than this steps down one stage,
    which stays the run's top stage; 0: off"""
    value_warmup_updates: int = 0
    """updates at the start of a run in which only the value network learns: the policy's
    parameters are kept as they were (its gradients still feed the optimizer's moments). For
    --init-policy fine-tuning, whose value network starts fresh: a trained policy is not
    updated against the advantages of an untrained value function (0: off)"""
    value_warmup_learning_rate: float = 0.0
    """Adam's learning rate in the warm-up updates, which train the value network alone (0: the
    schedule's). A fine-tune's small learning rate fits a fresh value network slowly; the
    schedule after the warm-up is unchanged"""
    seed: int = 0
    """random seed"""

    def __post_init__(self):
        self.policy_hidden = tuple(int(size) for size in self.policy_hidden)
        self.value_hidden = tuple(int(size) for size in self.value_hidden)
        for name in ("num_envs", "num_steps", "num_minibatches", "update_epochs", "num_shards", "updates_per_chunk"):
            if getattr(self, name) < 1:
                raise ValueError(f"PPOConfig field '{name}' = {getattr(self, name)!r} must be at least 1")
        checks = (
            ("num_envs", self.num_envs % self.num_shards == 0, "must be divisible by num_shards"),
            (
                "num_minibatches",
                (self.num_envs * self.num_steps) % self.num_minibatches == 0
                and (self.num_envs // self.num_shards * self.num_steps) % self.num_minibatches == 0,
                "must divide the samples per update of every shard",
            ),
            ("total_timesteps", self.total_timesteps >= self.num_envs * self.num_steps,
             f"is less than one update: the minimum is num_envs * num_steps = {self.num_envs * self.num_steps}"),
            ("activation", self.activation in ("relu", "tanh"), "must be relu or tanh"),
            ("num_runs", self.num_runs >= 1, "must be at least 1"),
            ("policy_std_min", math.isfinite(self.policy_std_min) and 0.0 <= self.policy_std_min < 1.0,
             "must be in [0, 1)"),
            ("speed_gate_success", 0.0 <= self.speed_gate_success <= 1.0, "must be in [0, 1] (0: off)"),
            ("speed_gate_window", self.speed_gate_window >= 1, "must be at least 1"),
            ("value_warmup_updates", self.value_warmup_updates >= 0, "must be at least 0 (0: off)"),
            ("value_warmup_learning_rate",
             math.isfinite(self.value_warmup_learning_rate) and self.value_warmup_learning_rate >= 0.0,
             "must be a finite number of at least 0 (0: the schedule's)"),
            ("speed_gate_fallback", not self.speed_gate_fallback or 0.0 < self.speed_gate_fallback < self.speed_gate_success,
             f"must be in (0, speed_gate_success = {self.speed_gate_success!r}) (0: off)"),
        )
        for name, ok, message in checks:
            if not ok:
                raise ValueError(f"PPOConfig field '{name}' = {getattr(self, name)!r} {message}")

    @property
    def steps_per_update(self) -> int:
        return self.num_envs * self.num_steps

    @property
    def num_updates(self) -> int:
        return self.total_timesteps // self.steps_per_update


class EpisodeTracker(NamedTuple):
    """Per-environment sums of the episodes in progress."""

    episode_return: jax.Array  # (N,)
    length: jax.Array  # (N,)
    reward_terms: dict  # {"reward/<term>": (N,)}
    speed_sum: jax.Array  # (N,) sum of the per-step metric "speed_mps" (0 without one), m/s

SPEED_METRIC = "speed_mps"
FROM_CHECKPOINT_INFO = "from_checkpoint"  # env info: 1 where the episode started from a stored checkpoint


class TrainState(NamedTuple):
    """Everything one shard carries between updates (a leading (S,) axis in front of all of it)."""

    params: dict  # networks.init_actor_critic; identical on all shards
    opt_state: Any  # optax state; identical on all shards
    obs_stats: RunningStats  # identical on all shards
    update_step: jax.Array  # () int32
    rng: jax.Array  # (2,) uint32, different per shard
    env_state: Any  # (N/S, ...) batched env State
    episodes: EpisodeTracker
    gate: Any = None  # speed_gate.GateState with speed_gate_success, else None; identical on all shards


class Transition(NamedTuple):
    obs_norm: jax.Array  # (N, obs_size) normalized with the statistics of the rollout's start
    action: jax.Array  # (N, A) unclipped Gaussian sample
    log_prob: jax.Array  # (N,)
    value: jax.Array  # (N,)
    reward: jax.Array  # (N,)
    terminated: jax.Array  # (N,) float
    done: jax.Array  # (N,) float, terminated or truncated
    terminal_value: jax.Array  # (N,) V(terminal_obs), used where done and not terminated


def _replace(state, **changes):
    """Replace fields of an env State, whether a flax/chex struct, a NamedTuple or a dataclass."""
    if hasattr(state, "replace"):
        return state.replace(**changes)
    if hasattr(state, "_replace"):
        return state._replace(**changes)
    return dataclasses.replace(state, **changes)


def _with_train_progress(env_state, progress):
    if "train_progress" not in env_state.info:
        return env_state
    info = dict(env_state.info)
    info["train_progress"] = jnp.full_like(info["train_progress"], progress)
    return _replace(env_state, info=info)


def _is_reward_term(name: str) -> bool:
    return name.startswith("reward/")


class JaxPPO:
    """A compiled PPO trainer for one config and env; see `make_train`."""

    def __init__(self, config: PPOConfig, env, devices=None, speed_schedule=None):
        self.config = config
        self.env = env
        # The env's speed curriculum ((start progress, v_max), ...), which the gate holds back.
        self.speed_schedule = None if speed_schedule is None else tuple(tuple(map(float, e)) for e in speed_schedule)
        if config.speed_gate_success and not self.speed_schedule:
            raise ValueError(f"PPOConfig field 'speed_gate_success' = {config.speed_gate_success!r}: "
                             "this env has no speed curriculum to gate")
        self.obs_size = int(env.observation_size)
        self.action_size = int(env.action_size)
        self.envs_per_shard = config.num_envs // config.num_shards
        self.minibatch_size = self.envs_per_shard * config.num_steps // config.num_minibatches
        gradient_steps = max(config.num_updates, 1) * config.update_epochs * config.num_minibatches
        self.learning_rate = optax.linear_schedule(config.learning_rate_start, config.learning_rate_end, gradient_steps)
        if config.value_warmup_updates > 0 and config.value_warmup_learning_rate > 0.0:
            schedule = self.learning_rate
            warmup_steps = config.value_warmup_updates * config.update_epochs * config.num_minibatches
            self.learning_rate = lambda step: jnp.where(step < warmup_steps, config.value_warmup_learning_rate,
                                                        schedule(step))
        self.optimizer = optax.chain(
            optax.clip_by_global_norm(config.max_grad_norm),
            optax.adam(self.learning_rate, eps=1e-5),
        )
        self.num_runs = config.num_runs
        if self.num_runs > 1 and self.num_runs > getattr(env, "num_variants", 0):
            raise ValueError(
                f"PPOConfig field 'num_runs' = {self.num_runs} needs an env with at least that many variants "
                f"(this env has {getattr(env, 'num_variants', 0)})"
            )
        self.mesh = None
        if devices is not None:
            devices = list(devices)
            if len(devices) != config.num_shards:
                raise ValueError(
                    f"PPOConfig field 'num_shards' = {config.num_shards} must equal the number of devices ({len(devices)})"
                )
            self.mesh = Mesh(np.array(devices), (AXIS,))
        self._init = self._parallel(self._over_runs(self._init_shard))
        self._init_params = jax.jit(self._params_of_runs)
        self._chunks = {}

    # ----- running a per-shard function on all shards (and all runs) -----
    def _over_runs(self, shard_fn: Callable):
        """The per-shard function of one run, vmapped over the run axis when there are several."""
        return shard_fn if self.num_runs == 1 else jax.vmap(shard_fn)

    def _parallel(self, shard_fn: Callable):
        """jit(fn) over the leading shard axis of every argument and result."""
        if self.mesh is None:
            return jax.jit(jax.vmap(shard_fn, axis_name=AXIS))

        def one_shard_per_device(*args):
            squeezed = jax.tree.map(lambda x: x[0], args)
            return jax.tree.map(lambda x: x[None], shard_fn(*squeezed))

        spec = PartitionSpec(AXIS)
        return jax.jit(
            jax.shard_map(one_shard_per_device, mesh=self.mesh, in_specs=spec, out_specs=spec, check_vma=False)
        )

    def _broadcast(self, tree):
        """Give every leaf a leading shard axis with S identical copies."""
        shards = self.config.num_shards
        return jax.tree.map(lambda x: jnp.broadcast_to(jnp.asarray(x), (shards, *jnp.shape(x))), tree)

    # ----- per-shard building blocks -----
    def _normalize(self, stats: RunningStats, obs):
        if not self.config.normalize_obs:
            return obs
        return normalize_obs(obs, stats.mean, stats.var, self.config.obs_epsilon, self.config.obs_clip, jnp)

    def _params_of_runs(self, rng):
        """The initial network parameters of each run, from its key (the same on every shard).

        Built one run after another (lax.map) and outside the shard vmap, not vmapped: XLA's CPU
        runtime deadlocks on a program with several batched QR decompositions (the orthogonal
        init), e.g. two runs of the default networks. (On the GPU, populations trained before
        this was done; the keys and so the numbers are the same either way.)"""
        cfg = self.config

        def one_run(run_rng):
            params_key, _ = jax.random.split(run_rng)
            return networks.init_actor_critic(
                params_key, self.obs_size, self.action_size, cfg.policy_hidden, cfg.value_hidden, cfg.init_log_std
            )

        return one_run(rng) if self.num_runs == 1 else jax.lax.map(one_run, rng)

    def _init_shard(self, rng, variant, params):
        shard = jax.lax.axis_index(AXIS)
        env_key = jax.random.fold_in(rng, shard + 1)
        env_key, reset_key = jax.random.split(env_key)
        reset_keys = jax.random.split(reset_key, self.envs_per_shard)
        if self.num_runs == 1:
            env_state = jax.vmap(self.env.reset)(reset_keys)
        else:
            env_state = jax.vmap(lambda key: self.env.reset(key, variant=variant))(reset_keys)
        zeros = jnp.zeros(self.envs_per_shard)
        episodes = EpisodeTracker(
            zeros, zeros, {name: zeros for name in env_state.metrics if _is_reward_term(name)}, zeros
        )
        return TrainState(
            params=params,
            opt_state=self.optimizer.init(params),
            obs_stats=init_stats(self.obs_size),
            update_step=jnp.zeros((), jnp.int32),
            rng=env_key,
            env_state=env_state,
            episodes=episodes,
            gate=self._initial_gate(),
        )

    @property
    def gated(self) -> bool:
        return bool(self.config.speed_gate_success)

    def _initial_gate(self):
        if not self.gated:
            return None
        return initial_gate(len(self.speed_schedule), self.config.speed_gate_window, jnp)

    def _progress(self, update_step, gate):
        """The training progress the environments get (and the CLI exports with the policy,
        mjquad.task.curriculum.training_progress): the fraction of the run's updates done, each
        the same number of env steps, held by the speed gate where there is one."""
        progress = training_progress(jnp.asarray(update_step).astype(jnp.float32), self.config.num_updates, jnp)
        return progress if gate is None else gated_progress(gate, self.speed_schedule, progress, jnp)

    def _rollout(self, state: TrainState):
        """num_steps environment steps of all envs of the shard. Returns (state, transitions, log sums)."""
        cfg = self.config
        params, stats = state.params, state.obs_stats
        progress = self._progress(state.update_step, state.gate)
        policy_log_std = params["policy"]["log_std"]

        def step(carry, _):
            env_state, episodes, rollout_stats, log_sums, rng = carry
            rng, noise_key = jax.random.split(rng)
            obs_norm = self._normalize(stats, env_state.obs)  # (N, obs_size)
            mean = networks.policy_mean(params["policy"], obs_norm, cfg.activation)  # (N, A)
            action = mean + jnp.exp(policy_log_std) * jax.random.normal(noise_key, mean.shape)
            log_prob = networks.gaussian_log_prob(mean, policy_log_std, action)
            value = networks.value(params["value"], obs_norm, cfg.activation)
            next_state = jax.vmap(self.env.step)(
                _with_train_progress(env_state, progress), jnp.clip(action, -1.0, 1.0)
            )
            terminal_obs_norm = self._normalize(stats, next_state.info["terminal_obs"])
            terminal_value = networks.value(params["value"], terminal_obs_norm, cfg.activation)
            terminated = next_state.terminated.astype(jnp.float32)
            done = jnp.maximum(terminated, next_state.truncated.astype(jnp.float32))
            episodes, log_sums = self._track_episodes(
                episodes, log_sums, next_state, done, env_state.info.get(FROM_CHECKPOINT_INFO)
            )
            rollout_stats = update_stats(rollout_stats, env_state.obs)
            transition = Transition(
                obs_norm, action, log_prob, value, cfg.reward_scale * next_state.reward.astype(jnp.float32),
                terminated, done, terminal_value,
            )
            return (next_state, episodes, rollout_stats, log_sums, rng), transition

        log_sums = self._empty_log_sums(state.env_state.metrics, state.env_state.info)
        carry = (state.env_state, state.episodes, init_stats(self.obs_size), log_sums, state.rng)
        (env_state, episodes, rollout_stats, log_sums, rng), transitions = jax.lax.scan(
            step, carry, None, length=cfg.num_steps
        )
        last_value = networks.value(params["value"], self._normalize(stats, env_state.obs), cfg.activation)
        state = state._replace(env_state=env_state, episodes=episodes, rng=rng)
        return state, transitions, last_value, rollout_stats, log_sums

    @staticmethod
    def _empty_log_sums(metrics, info):
        sums = {"episode/count": jnp.zeros(()), "episode/return": jnp.zeros(()), "episode/length": jnp.zeros(())}
        sums.update({f"episode/{name}": jnp.zeros(()) for name in metrics})
        if SPEED_METRIC in metrics:
            sums["episode/mean_speed_mps"] = jnp.zeros(())
        if FROM_CHECKPOINT_INFO in info and "success" in metrics:
            sums.update({"track_start/count": jnp.zeros(()), "track_start/success": jnp.zeros(())})
        return sums

    @staticmethod
    def _track_episodes(episodes: EpisodeTracker, log_sums, next_state, done, from_checkpoint=None):
        """Add this step to the running episodes; move finished ones into the log sums.

        Reward terms are summed over the episode; other metrics (success, speed, waypoints) are
        the value reported at the episode's last step; "episode/mean_speed_mps" is the mean of the
        per-step speed over the episode (the speed study's training speed, README "Speed").
        from_checkpoint ((N,), the flag of the episodes this step belongs to): "track_start/success"
        counts only the episodes that started at the track's start, so it is a full-track success
        rate, the one evaluation measures, where "episode/success" also counts the episodes that
        started from a stored checkpoint partway along the path and flew only the rest of it.
        """
        episode_return = episodes.episode_return + next_state.reward
        length = episodes.length + 1.0
        terms = {name: total + next_state.metrics[name] for name, total in episodes.reward_terms.items()}
        speed_sum = episodes.speed_sum + next_state.metrics.get(SPEED_METRIC, 0.0)
        log_sums = dict(log_sums)
        if "episode/mean_speed_mps" in log_sums:
            log_sums["episode/mean_speed_mps"] += (speed_sum / length * done).sum()
        log_sums["episode/count"] += done.sum()
        log_sums["episode/return"] += (episode_return * done).sum()
        log_sums["episode/length"] += (length * done).sum()
        if "track_start/count" in log_sums:
            from_start = done * (1.0 - from_checkpoint)
            log_sums["track_start/count"] += from_start.sum()
            log_sums["track_start/success"] += (next_state.metrics["success"] * from_start).sum()
        for name, value in next_state.metrics.items():
            finished_value = terms[name] if _is_reward_term(name) else value
            log_sums[f"episode/{name}"] += (finished_value * done).sum()
        keep = 1.0 - done
        episodes = EpisodeTracker(
            episode_return * keep, length * keep, {name: total * keep for name, total in terms.items()},
            speed_sum * keep,
        )
        return episodes, log_sums

    def _loss(self, params, batch: Transition, advantages, returns):
        cfg = self.config
        mean = networks.policy_mean(params["policy"], batch.obs_norm, cfg.activation)
        log_std = params["policy"]["log_std"]
        log_prob = networks.gaussian_log_prob(mean, log_std, batch.action)
        log_ratio = log_prob - batch.log_prob
        ratio = jnp.exp(log_ratio)
        clipped_ratio = jnp.clip(ratio, 1.0 - cfg.clip_coef, 1.0 + cfg.clip_coef)
        policy_loss = -jnp.minimum(ratio * advantages, clipped_ratio * advantages).mean()

        new_value = networks.value(params["value"], batch.obs_norm, cfg.activation)
        value_loss = (new_value - returns) ** 2
        if cfg.clip_value_loss:
            clipped_value = batch.value + jnp.clip(new_value - batch.value, -cfg.clip_coef, cfg.clip_coef)
            value_loss = jnp.maximum(value_loss, (clipped_value - returns) ** 2)
        value_loss = 0.5 * value_loss.mean()
        entropy = networks.gaussian_entropy(log_std)
        total = policy_loss + cfg.vf_coef * value_loss - cfg.ent_coef * entropy
        diagnostics = {
            "loss/policy": policy_loss,
            "loss/value": value_loss,
            "loss/entropy": entropy,
            "loss/approx_kl": ((ratio - 1.0) - log_ratio).mean(),
            "loss/clip_fraction": (jnp.abs(ratio - 1.0) > cfg.clip_coef).mean(),
        }
        return total, diagnostics

    def _minibatch_step(self, carry, minibatch):
        params, opt_state = carry
        batch, advantages, returns = minibatch
        if self.config.normalize_advantages:
            # Statistics of the global minibatch (all shards' parts), so sharding does not change the math.
            mean = jax.lax.pmean(advantages.mean(), AXIS)
            var = jax.lax.pmean(((advantages - mean) ** 2).mean(), AXIS)
            advantages = (advantages - mean) / (jnp.sqrt(var) + 1e-8)
        grads, diagnostics = jax.grad(self._loss, has_aux=True)(params, batch, advantages, returns)
        grads = jax.lax.pmean(grads, AXIS)
        updates, opt_state = self.optimizer.update(grads, opt_state, params)
        params = self._project_log_std(optax.apply_updates(params, updates))
        return (params, opt_state), diagnostics

    def _project_log_std(self, params):
        """Keep the policy's log std at or above log(policy_std_min) (a projection, so the
        gradient still moves it freely above the floor)."""
        if self.config.policy_std_min <= 0.0:
            return params
        policy = dict(params["policy"])
        policy["log_std"] = jnp.maximum(policy["log_std"], math.log(self.config.policy_std_min))
        return {**params, "policy": policy}

    def _sgd_epochs(self, params, opt_state, samples, key):
        """update_epochs passes of minibatch SGD over one shard's samples (Transition, advantages,
        returns), each pass in a fresh random order. Returns ((params, opt_state), diagnostics)."""
        cfg = self.config

        def epoch(carry, epoch_key):
            order = jax.random.permutation(epoch_key, self.envs_per_shard * cfg.num_steps)
            minibatches = jax.tree.map(
                lambda x: x[order].reshape(cfg.num_minibatches, self.minibatch_size, *x.shape[1:]), samples
            )
            return jax.lax.scan(self._minibatch_step, carry, minibatches)

        return jax.lax.scan(epoch, (params, opt_state), jax.random.split(key, cfg.update_epochs))

    def _update_shard(self, state: TrainState, _=None):
        """One PPO update: rollout, normalizer merge, GAE, epochs of minibatch SGD. Returns (state, log)."""
        cfg = self.config
        state, transitions, last_value, rollout_stats, log_sums = self._rollout(state)
        next_values = jnp.concatenate([transitions.value[1:], last_value[None]], axis=0)  # (T, N)
        successor_values = bootstrap_values(next_values, transitions.terminal_value, transitions.done)
        advantages, returns = compute_gae(
            transitions.reward, transitions.value, successor_values, transitions.terminated, transitions.done,
            cfg.gamma, cfg.gae_lambda,
        )
        # Merge this rollout's observation moments of all shards into the running statistics.
        global_mean = jax.lax.pmean(rollout_stats.mean, AXIS)
        global_var = jax.lax.pmean(rollout_stats.var + (rollout_stats.mean - global_mean) ** 2, AXIS)
        obs_stats = merge_moments(state.obs_stats, global_mean, global_var, jax.lax.psum(rollout_stats.count, AXIS))

        samples = jax.tree.map(lambda x: x.reshape(-1, *x.shape[2:]), (transitions, advantages, returns))
        rng, shuffle_key = jax.random.split(state.rng)
        (params, opt_state), diagnostics = self._sgd_epochs(state.params, state.opt_state, samples, shuffle_key)
        if cfg.value_warmup_updates > 0:
            warming = state.update_step < cfg.value_warmup_updates
            kept = jax.tree.map(lambda old, new: jnp.where(warming, old, new), state.params["policy"], params["policy"])
            params = {**params, "policy": kept}
        log = {name: jax.lax.pmean(value.mean(), AXIS) for name, value in diagnostics.items()}
        log.update({name: jax.lax.psum(value, AXIS) for name, value in log_sums.items()})
        log["learning_rate"] = self.learning_rate(state.update_step * cfg.update_epochs * cfg.num_minibatches)
        gate = self._next_gate(state, log)
        state = state._replace(
            params=params, opt_state=opt_state, obs_stats=obs_stats, update_step=state.update_step + 1, rng=rng,
            gate=gate,
        )
        if gate is not None:  # the limit of the next rollout
            log["curriculum/progress"] = self._progress(state.update_step, gate)
            log["curriculum/speed_limit_mps"] = jnp.asarray([v for _, v in self.speed_schedule])[gate.stage]
        return state, log

    def _next_gate(self, state: TrainState, log: dict):
        """The gate after this update's finished episodes of all shards (log holds their sums)."""
        if state.gate is None:
            return None
        if "episode/success" not in log:
            raise ValueError(f"PPOConfig field 'speed_gate_success' = {self.config.speed_gate_success!r}: "
                             "this env reports no 'success' metric to gate on")
        cfg = self.config
        step_progress = training_progress((state.update_step + 1).astype(jnp.float32), cfg.num_updates, jnp)
        return gate_update(state.gate, self.speed_schedule, step_progress, log["episode/success"],
                           log["episode/count"], cfg.speed_gate_success, cfg.speed_gate_fallback, jnp)

    def _chunk(self, length: int):
        """The jitted chunk of `length` update slots; a chunk call does the first `num_updates`
        (a traced argument) and leaves the state unchanged in the rest, so the last, shorter chunk
        of a run needs no compilation of its own."""
        if length not in self._chunks:

            def chunk_shard(state, num_updates):
                def update_slot(state, slot):
                    new_state, log = self._update_shard(state)
                    active = slot < num_updates
                    state = jax.tree.map(lambda new, old: jnp.where(active, new, old), new_state, state)
                    return state, jax.tree.map(lambda value: jnp.where(active, value, 0.0), log)

                return jax.lax.scan(update_slot, state, jnp.arange(length))

            self._chunks[length] = self._parallel(self._over_runs(chunk_shard))
        return self._chunks[length]

    # ----- host-side API -----
    def init(self, rng, restored: dict | None = None,
             initial_policy: Policy | Sequence[Policy] | None = None) -> TrainState:
        """Fresh train state from a PRNG key (2,) uint32, or one continuing `restored`
        ({"params", "opt_state", "obs_stats", "update_step", "rng"} of one shard, e.g. a checkpoint;
        with several runs every leaf has the run axis first).

        initial_policy (a fresh state only): a trained Policy of this config's policy network, whose
        layers, log std (raised to policy_std_min) and observation normalizer every run starts
        from, or one such Policy per run (num_runs of them: each track of a population from its
        own policy): fine-tuning, with a fresh value network, optimizer and schedule."""
        runs = jnp.arange(self.num_runs)
        if restored is not None:
            steps = jnp.asarray(restored["update_step"], jnp.uint32)
            if self.num_runs == 1:
                rng = jax.random.fold_in(jnp.asarray(restored["rng"]), steps)
            else:
                rng = jax.vmap(jax.random.fold_in)(jnp.asarray(restored["rng"]), steps)
        elif self.num_runs > 1:
            rng = jax.vmap(lambda run: jax.random.fold_in(rng, run))(runs)  # (R, 2)
        variants = runs[0] if self.num_runs == 1 else runs
        if restored is None:
            params = self._init_params(rng)
        else:  # the restored networks, not fresh ones that would be replaced
            params = jax.tree.map(jnp.asarray, restored["params"])
        if initial_policy is not None:
            if restored is not None:
                raise ValueError("JaxPPO.init: an initial policy starts a fresh run, not a restored one")
            policy_params, obs_stats = self._initial_policies(initial_policy)
            params = self._project_log_std({**params, "policy": policy_params})
        state = self._init(self._broadcast(rng), self._broadcast(variants), self._broadcast(params))
        if initial_policy is not None:
            state = state._replace(obs_stats=self._broadcast(obs_stats))
        if restored is None:
            return state
        carried = {name: restored[name] for name in ("opt_state", "obs_stats") + (("gate",) if self.gated else ())}
        carried["update_step"] = jnp.asarray(restored["update_step"], jnp.int32)
        return state._replace(**self._broadcast(carried))

    def _initial_policies(self, initial_policy):
        """The policy networks and normalizers that init starts from: one Policy copied to every
        run, or one Policy per run stacked along the run axis."""
        policies = [initial_policy] if isinstance(initial_policy, Policy) else list(initial_policy)
        if len(policies) not in (1, self.num_runs):
            raise ValueError(f"JaxPPO.init: {len(policies)} initial policies for {self.num_runs} runs: "
                             "give one for every run, or one per run")
        trees = [initial_policy_params(policy, self.config, self.obs_size, self.action_size) for policy in policies]
        if len(trees) == 1:
            return self._for_each_run(trees[0])
        return jax.tree.map(lambda *leaves: jnp.stack(leaves), *trees)

    def _for_each_run(self, tree):
        """One copy of `tree` per run (a leading (R,) axis) when there are several."""
        if self.num_runs == 1:
            return tree
        return jax.tree.map(lambda leaf: jnp.broadcast_to(leaf, (self.num_runs, *jnp.shape(leaf))), tree)

    def run_chunk(self, state: TrainState, num_updates: int | None = None):
        """Run `num_updates` (default updates_per_chunk) updates in one jitted call.

        Returns (state, log) with log {name: (num_updates,) NumPy array}: loss diagnostics, the
        learning rate and the sums "episode/count", "episode/return", "episode/<metric>" of the
        episodes that ended in each update.
        """
        num_updates = num_updates or self.config.updates_per_chunk
        length = max(num_updates, self.config.updates_per_chunk)
        counts = jnp.full((self.config.num_shards,) + ((self.num_runs,) if self.num_runs > 1 else ()), num_updates)
        state, log = self._chunk(length)(state, counts)
        return state, {name: first_shard(value)[..., :num_updates] for name, value in log.items()}

    def shard0(self, state: TrainState) -> dict:
        """Host copies of the replicated parts of the state (for checkpoints and export)."""
        host = {
            "params": jax.tree.map(first_shard, state.params),
            "opt_state": jax.tree.map(first_shard, state.opt_state),
            "obs_stats": jax.tree.map(first_shard, state.obs_stats),
            "update_step": first_shard(state.update_step),
            "rng": first_shard(state.rng),
        }
        if self.gated:
            host["gate"] = jax.tree.map(first_shard, state.gate)
        return host

    def progress(self, state: TrainState, run: int = 0) -> float:
        """The training progress run `run`'s environments are at (held by its speed gate where
        there is one): what its exported policy stores. Computed on the host in float64, as the
        SB3 trainer does: a stage start held in float32 may round below the start it stands for."""
        host = self.shard0(state)
        progress = float(training_progress(int(np.ravel(host["update_step"])[0]), self.config.num_updates))
        if not self.gated:
            return progress
        gate = jax.tree.map(lambda leaf: np.asarray(leaf[run] if self.num_runs > 1 else leaf), host["gate"])
        return float(gated_progress(gate, self.speed_schedule, progress))

    def checkpoint_template(self) -> dict:
        """Shapes and dtypes of `shard0`'s result, without computing anything (checkpoint loading)."""

        def build():
            cfg = self.config
            params = networks.init_actor_critic(
                jax.random.PRNGKey(0), self.obs_size, self.action_size, cfg.policy_hidden, cfg.value_hidden, cfg.init_log_std
            )
            return {
                "params": params,
                "opt_state": self.optimizer.init(params),
                "obs_stats": init_stats(self.obs_size),
                "update_step": jnp.zeros((), jnp.int32),
                "rng": jax.random.PRNGKey(0),
                **({"gate": self._initial_gate()} if self.gated else {}),
            }

        template = jax.eval_shape(build)
        if self.num_runs == 1:
            return template
        return jax.tree.map(lambda leaf: jax.ShapeDtypeStruct((self.num_runs, *leaf.shape), leaf.dtype), template)

    def env_steps(self, state: TrainState) -> int:
        """Env steps done by one run (all runs advance together)."""
        return int(np.ravel(first_shard(state.update_step))[0]) * self.config.steps_per_update

    def export_policy(self, state: TrainState, env_config=None, platform_params=None, metadata=None,
                      run: int = 0) -> Policy:
        """The NumPy policy of the current parameters and normalizer (of run `run` when there are several)."""
        host = self.shard0(state)
        if self.num_runs > 1:
            host = jax.tree.map(lambda leaf: leaf[run], host)
        return policy_from_params(host["params"], host["obs_stats"], self.config, env_config, platform_params, metadata)

    def __call__(self, rng, on_chunk: Callable | None = None, state: TrainState | None = None):
        """Train to total_timesteps from `state` (or a fresh one from rng); on_chunk(state, log) runs
        between jitted chunks. Returns the final state."""
        if state is None:
            state = self.init(rng)
        remaining = self.config.num_updates - self.env_steps(state) // self.config.steps_per_update
        while remaining > 0:
            num_updates = min(self.config.updates_per_chunk, remaining)
            state, log = self.run_chunk(state, num_updates)
            remaining -= num_updates
            if on_chunk is not None:
                on_chunk(state, log)
        return state


def first_shard(value) -> np.ndarray:
    """The first shard's slice of a leaf with a leading shard axis, as NumPy (works across hosts)."""
    return np.asarray(value.addressable_shards[0].data[0])


def initial_policy_params(policy: Policy, config: PPOConfig, obs_size: int, action_size: int):
    """The policy network ({"layers", "log_std"}) and the normalizer (RunningStats) of a trained
    Policy, checked against the networks and normalization this config trains; a mismatch is a
    ValueError that names the file and the field."""
    expected = [obs_size, *config.policy_hidden, action_size]
    sizes = [policy.obs_size] + [weight.shape[1] for weight, _ in policy.layers]
    if sizes != expected:
        raise ValueError(f"{policy.source}: field 'layer_<i>/weight': layer sizes {sizes} do not match this "
                         f"run's policy network {expected} (observation size, policy_hidden, action size)")
    if policy.activation != config.activation:
        raise ValueError(f"{policy.source}: field 'activation' = {policy.activation!r}: this run trains "
                         f"activation = {config.activation!r}")
    if not config.normalize_obs:
        raise ValueError(f"{policy.source}: PPOConfig field 'normalize_obs' = False: the policy's observation "
                         "normalizer would be dropped, and its network expects normalized observations")
    for name in ("obs_epsilon", "obs_clip"):
        if not math.isclose(float(getattr(policy, name)), float(getattr(config, name)), rel_tol=1e-6):
            raise ValueError(f"{policy.source}: field '{name}' = {float(getattr(policy, name))!r}: this run "
                             f"normalizes with {name} = {getattr(config, name)!r}")
    if not np.all(policy.action_scale == 1.0):
        raise ValueError(f"{policy.source}: field 'action_scale' = {policy.action_scale.tolist()}: JAX PPO "
                         "trains unscaled actions (all 1)")
    params = {"layers": [{"weight": jnp.asarray(weight), "bias": jnp.asarray(bias)} for weight, bias in policy.layers],
              "log_std": jnp.asarray(policy.log_std)}
    # The statistics weigh against new batches by their count: as many observations as the
    # policy's training saw (its env steps), so that fine-tuning does not reset them at once.
    count = float(policy.metadata.get("env_steps") or 1.0)
    stats = RunningStats(jnp.asarray(policy.obs_mean), jnp.asarray(policy.obs_var), jnp.asarray(count, jnp.float32))
    return params, stats


def policy_from_params(params, obs_stats, config: PPOConfig, env_config=None, platform_params=None, metadata=None):
    """Build the exported NumPy Policy from host parameters and normalizer statistics."""
    layers = [(np.asarray(layer["weight"]), np.asarray(layer["bias"])) for layer in params["policy"]["layers"]]
    obs_size = layers[0][0].shape[0]
    if config.normalize_obs:
        mean, var = np.asarray(obs_stats.mean), np.asarray(obs_stats.var)
        epsilon, clip = config.obs_epsilon, config.obs_clip
    else:  # identity normalization
        mean, var, epsilon, clip = np.zeros(obs_size), np.ones(obs_size), 0.0, math.inf
    return Policy(
        layers=layers,
        activation=config.activation,
        log_std=np.asarray(params["policy"]["log_std"]),
        obs_mean=mean,
        obs_var=var,
        obs_epsilon=epsilon,
        obs_clip=clip,
        env_config=env_config or {},
        platform_params=platform_params or {},
        metadata={"trainer": "jax_ppo", **(metadata or {})},
    )


def make_train(config: PPOConfig, env, devices=None, speed_schedule=None) -> JaxPPO:
    """purejaxrl-style entry point: `train = make_train(config, env); state = train(rng)`.

    devices: None to run all config.num_shards shards on the default device (vmap), or a list of
    config.num_shards devices (e.g. jax.devices()) to place one shard on each.
    speed_schedule: the env's speed curriculum, which config.speed_gate_success gates.
    """
    return JaxPPO(config, env, devices, speed_schedule)
