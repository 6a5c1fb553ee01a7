"""Evaluation episodes during training: one flight of the current policy every N env steps.

Each evaluation exports the current policy (mjquad.policy format), flies ONE episode with it on
the CPU environment (eval mode: track start, final speed limit, deterministic actions; see
mjquad.evaluation) on the run's track, and writes

  <run_dir>/eval/step_<N>/telemetry.csv   one row per control step (columns: TELEMETRY_COLUMNS)
  <run_dir>/eval/step_<N>/trajectory.png  trajectory + telemetry figure (thesis §4.3)
  <run_dir>/eval/step_<N>/policy.npz      the policy that flew, for `mjquad eval` / `render`

and logs eval/return, eval/success, eval/flight_time_s (NaN unless the track was finished),
eval/episode_steps, eval/waypoints_passed, eval/mean_speed_mps and eval/min_clearance_m through
the run's RunLogger at step N.

With `runs` > 1 (`mjquad train --eval-runs K`) each evaluation flies K runs at once instead, seeded
SELECTION_SEED + i (disjoint from the seeds 0, 1, ... that `mjquad eval` and `compare` fly, so a
snapshot chosen on these flights is not chosen on the runs that report it); the files and the
per-episode scalars are run 0's, and eval/success_rate, eval/best_flight_time_s and
eval/mean_flight_time_s summarize the K. Either way the evaluator keeps the best policy it has
flown, by success rate and then mean flight time, as <run_dir>/best_policy.npz with
best_policy.json (its env steps and figures): the snapshot to ship where training goes on past
the best one.

The flights run on one worker thread, so a GPU trainer keeps training while the CPU flies; at most
one flight is in flight, a due evaluation waits for the previous one. Their scalars are logged
by the training thread when they are collected (rows may follow later training rows).
"""

from __future__ import annotations

import copy
import json
import shutil
import sys
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from mjquad_train.envs import TOY_ENV_ID

# Outcomes (mjquad.evaluation.rollout.OUTCOMES) that end an episode by truncation, not termination.
TRUNCATING_OUTCOMES = ("timeout", "stopped")
# First seed of the flights of an evaluation of several runs (see the module docs).
SELECTION_SEED = 10_000
BEST_POLICY_FILE = "best_policy.npz"
BEST_RECORD_FILE = "best_policy.json"


def evaluation_track(env_id: str) -> str | None:
    """The track an evaluation of `env_id` flies (EnvSpec.evaluation_track: <scene>_0 or the
    first eval-enabled track of a multi-track ID), or None for IDs without one (the toy task,
    the procedural families)."""
    from mjquad.world.specs import SPECS

    if env_id == TOY_ENV_ID or env_id not in SPECS:
        return None
    return SPECS[env_id].evaluation_track()


def telemetry_columns(reward_terms) -> list[str]:
    """Header of telemetry.csv for the given reward term names."""
    return ["step", "t_s", "x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps", "speed_mps",
            "qw", "qx", "qy", "qz", "wx_radps", "wy_radps", "wz_radps", "thrust_n",
            "command_thrust", "command_rate_x", "command_rate_y", "command_rate_z", "reward",
            *[f"reward/{name}" for name in reward_terms],
            "waypoints_passed", "clearance_m", "terminated", "truncated", "done"]


def telemetry_table(log, run: int = 0) -> tuple[list[str], np.ndarray]:
    """(header, rows (T, C)) of run `run` of a FlightLog: row k-1 describes control step k = 1..T.

    A row holds the state after step k (time, position m, velocity m/s, speed m/s, quaternion
    [w, x, y, z], body rates rad/s, collective rotor thrust N, waypoints passed, clearance = SDF of
    the centre minus the collision radius, m), the normalized command sent before it (collective
    thrust and body-rate set points in [-1, 1]), its reward and scaled reward terms (the terms sum
    to the reward), and the done flags (set on the last row only).
    """
    end = int(log.end_step[run])  # T: number of control steps of the episode
    after = slice(1, end + 1)  # samples after each step (index 0 is the start state)
    velocity = log.velocity_mps[run, after]  # (T, 3)
    terms = [log.reward_terms[name][run, :end, None] for name in log.reward_terms]  # [(T, 1)]
    last = np.arange(1, end + 1)[:, None] == end  # (T, 1)
    truncated = str(log.outcome[run]) in TRUNCATING_OUTCOMES
    rows = np.concatenate([
        np.arange(1, end + 1)[:, None],
        log.time_s[after, None],
        log.position_m[run, after],
        velocity,
        np.linalg.norm(velocity, axis=-1)[:, None],
        log.quaternion[run, after],
        log.body_rates_radps[run, after],
        log.thrust_n[run, after, None],
        log.actions[run, :end],
        log.reward[run, :end, None],
        *terms,
        log.waypoints_passed[run, after, None],
        log.sdf_m[run, after, None] - log.collision_radius_m,
        last & (not truncated),
        last & truncated,
        last,
    ], axis=1).astype(np.float64)
    return telemetry_columns(log.reward_terms), rows


def write_telemetry_csv(path, log, run: int = 0) -> Path:
    """Write telemetry_table(log, run) as CSV (integers as integers, floats to 9 digits)."""
    header, rows = telemetry_table(log, run)
    integer_columns = {"step", "waypoints_passed", "terminated", "truncated", "done"}
    formats = ["%d" if name in integer_columns else "%.9g" for name in header]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, rows, fmt=formats, delimiter=",", header=",".join(header), comments="")
    return path


@dataclass(frozen=True)
class EvaluationEpisode:
    """What one evaluation flight produced."""

    env_steps: int
    folder: Path
    scalars: dict  # "eval/<name>" -> float


def _episode_scalars(log) -> dict:
    """Run 0's scalars and, for a log of several runs, their summary."""
    from mjquad.evaluation.metrics import run_results, summarize

    results = run_results(log)
    result = results[0]
    end = int(log.end_step[0])
    summary = {}
    if len(results) > 1:
        overall = summarize(results, "", "", SELECTION_SEED)
        summary = {
            "eval/success_rate": overall.success_rate,
            "eval/best_flight_time_s": float("nan") if overall.best_time_s is None else overall.best_time_s,
            "eval/mean_flight_time_s": float("nan") if overall.mean_time_s is None else overall.mean_time_s,
        }
    return {**summary,
        "eval/return": float(np.sum(log.reward[0, :end])),
        "eval/success": float(result.success),
        "eval/flight_time_s": float("nan") if result.flight_time_s is None else result.flight_time_s,
        "eval/episode_steps": float(end),
        "eval/waypoints_passed": float(result.waypoints_passed),
        "eval/mean_speed_mps": result.mean_speed_mps,
        "eval/min_clearance_m": result.min_clearance_m,
    }


def selection_key(scalars: dict) -> tuple:
    """How evaluations rank (higher is better): success rate, then the shorter mean flight time."""
    success = scalars.get("eval/success_rate", scalars["eval/success"])
    time_s = scalars.get("eval/mean_flight_time_s", scalars["eval/flight_time_s"])
    finished = time_s is not None and np.isfinite(time_s)  # best_policy.json stores NaN as null
    return (success, -time_s if finished else -np.inf)


class EpisodeFlier:
    """Flies evaluation episodes of policies on one track; keeps its CPU environment between
    flights (rebuilt only when a policy asks for another task config or platform)."""

    def __init__(self, track: str, seed: int = 0, runs: int = 1):
        from mjquad.world.tracks import load_track

        if runs < 1:
            raise ValueError(f"--eval-runs: expected >= 1 runs, got {runs}")
        self.track_name = track
        self.track = load_track(track)
        self.runs = int(runs)
        self.seed = int(seed) if runs == 1 else SELECTION_SEED
        self._env = None
        self._env_setup = None

    def _env_for(self, task_config, platform):
        from mjquad.backends.mujoco_cpu import MjQuadEnv, MjQuadVectorEnv

        if self._env is None or (task_config, platform) != self._env_setup:
            self.close()
            if self.runs == 1:
                self._env = MjQuadEnv([self.track_name], task_config, platform=platform)
            else:  # one thread: the flights share the CPU with training
                self._env = MjQuadVectorEnv([self.track_name], self.runs, task_config, nthread=1, platform=platform)
            self._env_setup = (task_config, platform)
        return self._env

    def fly(self, policy, env_steps: int, folder) -> EvaluationEpisode:
        """Fly `runs` episodes of `policy` (mjquad.policy.Policy) and write run 0's files into `folder`."""
        from mjquad.evaluation.pilots import PolicyPilot, evaluation_config, pilot_platform
        from mjquad.evaluation.plots import flight_figure
        from mjquad.evaluation.rollout import fly

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        pilot = PolicyPilot(policy, name=f"step {env_steps:,}")
        env = self._env_for(evaluation_config(pilot), pilot_platform(pilot))
        log = fly(env, pilot, self.track, seed=self.seed)
        policy.save(folder / "policy.npz")
        write_telemetry_csv(folder / "telemetry.csv", log)
        flight_figure(log, self.track, folder / "trajectory.png", sdf_grid=env.world.scene.sdf)
        return EvaluationEpisode(int(env_steps), folder, _episode_scalars(log))

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env = None


class PeriodicEvaluator:
    """Schedules evaluation flights during a run and logs their scalars.

    every_steps: env steps between flights (0 disables them, the final one too); final_steps: the
    run's last env step (the flight there is `finish`'s, made with the final policy);
    start_steps: env steps already done (a resumed run keeps its schedule); logger: the run's
    RunLogger (None: scalars are only returned); track: the track to fly (default: the env ID's,
    see evaluation_track); background: fly on a worker thread.
    """

    def __init__(self, run_dir, env_id: str, every_steps: int, final_steps: int, logger=None,
                 start_steps: int = 0, seed: int = 0, background: bool = True, track: str | None = None,
                 runs: int = 1):
        if every_steps < 0:
            raise ValueError(f"--eval-every: expected >= 0 env steps, got {every_steps}")
        self.run_dir = Path(run_dir)
        self.eval_dir = self.run_dir / "eval"
        self.every_steps = int(every_steps)
        self.final_steps = int(final_steps)
        self.logger = logger
        self.track = (track or evaluation_track(env_id)) if self.every_steps > 0 else None
        if self.every_steps > 0 and self.track is None:
            print(f"mjquad train: note: no evaluation flights for '{env_id}' (it has no track to fly)",
                  file=sys.stderr)
        self.enabled = self.track is not None
        self._flier = EpisodeFlier(self.track, seed, runs) if self.enabled else None
        self._executor = ThreadPoolExecutor(max_workers=1) if (self.enabled and background) else None
        self._pending: list[Future] = []
        self._last_steps = int(start_steps)
        self.episodes: list[EvaluationEpisode] = []

    def due(self, env_steps: int) -> bool:
        """Whether a periodic flight is due at env_steps (never at or past final_steps)."""
        return (self.enabled and env_steps < self.final_steps
                and env_steps - self._last_steps >= self.every_steps)

    def maybe_evaluate(self, env_steps: int, make_policy: Callable[[], object]) -> bool:
        """Collect finished flights; start one with make_policy() if due. Returns whether it did."""
        self.collect(wait=False)
        if not self.due(env_steps):
            return False
        self._start(env_steps, make_policy())
        return True

    def finish(self, env_steps: int, policy) -> list[EvaluationEpisode]:
        """Fly the final policy, wait for every flight, log them, release the environment.
        Returns every episode this evaluator flew."""
        if self.enabled:
            self._start(env_steps, policy)
        self.collect(wait=True)
        self.close()
        return self.episodes

    def _start(self, env_steps: int, policy) -> None:
        self._last_steps = env_steps
        # A copy: a trainer may keep updating the arrays the exported policy shares with it.
        policy = copy.deepcopy(policy)
        folder = self.eval_dir / f"step_{int(env_steps)}"
        if self._executor is None:
            self._record(self._flier.fly(policy, env_steps, folder))
            return
        self.collect(wait=True)  # at most one flight at a time
        self._pending.append(self._executor.submit(self._flier.fly, policy, env_steps, folder))

    def collect(self, wait: bool) -> None:
        """Log the flights that have finished (all of them, waiting, when `wait`)."""
        still_running = []
        for future in self._pending:
            if wait or future.done():
                self._record(future.result())  # re-raises a flight's error here
            else:
                still_running.append(future)
        self._pending = still_running

    def _record(self, episode: EvaluationEpisode) -> None:
        self.episodes.append(episode)
        if self.logger is not None:
            self.logger.write(episode.env_steps, episode.scalars)
        best = self.best()
        if best is None or selection_key(episode.scalars) > selection_key(best["scalars"]):
            shutil.copyfile(episode.folder / "policy.npz", self.run_dir / BEST_POLICY_FILE)
            scalars = {name: value if np.isfinite(value) else None for name, value in episode.scalars.items()}
            record = {"env_steps": episode.env_steps, "runs": self._flier.runs, "seed": self._flier.seed,
                      "scalars": scalars}
            (self.run_dir / BEST_RECORD_FILE).write_text(json.dumps(record, indent=1, allow_nan=False) + "\n")

    def best(self) -> dict | None:
        """The record of the best policy flown in this run so far (a resumed run's too), or None."""
        path = self.run_dir / BEST_RECORD_FILE
        return json.loads(path.read_text()) if path.is_file() else None

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None
        if self._flier is not None:
            self._flier.close()
