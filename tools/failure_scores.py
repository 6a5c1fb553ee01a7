"""Where a policy fails under training resets: the failure scores of failure-focused checkpoint
starts (TaskConfig.checkpoint_failure_focus, mjquad.task.checkpoints) after flying it.

    python tools/failure_scores.py --track office_3 --policy policies/office_3.v0_attempt.npz \\
        --env MjQuad-Office-v0

flies the policy (deterministic) in a CPU vector env with the training resets (half the
episodes start from a stored checkpoint) and prints the checkpoints that hold most of the
summed failure score, with the waypoints' arclengths to read them against. A failed episode
scores the checkpoint `checkpoint_failure_lookback_m` (2 m) behind the furthest point it
reached. The default focus is tiny, so that the scores are kept while the starts stay uniform;
a larger --focus shows the feedback of focused starts.
"""

import argparse

import numpy as np

from mjquad.backends.mujoco_cpu import make_vector_env
from mjquad.policy import Policy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--track", required=True)
    parser.add_argument("--policy", required=True, help="a policy .npz")
    parser.add_argument("--env", required=True, help="env ID, e.g. MjQuad-Office-v0")
    parser.add_argument("--envs", type=int, default=64)
    parser.add_argument("--steps", type=int, default=2000, help="control steps per env")
    parser.add_argument("--focus", type=float, default=1e-9,
                        help="checkpoint_failure_focus (default: scores kept, starts uniform)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--top", type=int, default=5, help="checkpoints to print")
    args = parser.parse_args()

    policy = Policy.load(args.policy)
    env = make_vector_env(args.env, args.envs, track=args.track, nthread=args.threads,
                          checkpoint_failure_focus=args.focus)
    obs, _ = env.reset(seed=0)
    ended = 0
    for _ in range(args.steps):
        obs, _, terminated, truncated, _ = env.step(policy.act(obs))
        ended += int(np.sum(terminated | truncated))
    bank = env.runner.world.bank
    count = int(bank.checkpoint_count[0])
    score = env.runner.checkpoints.failure_score[:, 0, :count].sum(axis=0)
    env.close()
    spacing = float(bank.checkpoint_spacing_m)
    print(f"{args.track}: {args.envs * args.steps} env steps, {ended} episodes ended, "
          f"{count} checkpoints every {spacing:g} m")
    if score.sum() == 0:
        print("  no failure scored")
        return
    share = score / score.sum()
    for c in np.argsort(share)[::-1][:args.top]:
        position = np.round(np.asarray(bank.checkpoint_position_m[0, c]), 2)
        print(f"  checkpoint {c} at {(c + 1) * spacing:g} m {position}: {share[c]:.1%}")
    waypoints = np.asarray(bank.progress_limit_m[0])[:int(bank.waypoint_count[0])]
    print("  waypoints at [m]:", np.round(waypoints, 1))


if __name__ == "__main__":
    main()
