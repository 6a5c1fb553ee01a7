"""The perception-aware flight task, written once as array functions for NumPy and jax.numpy.

Loading what it flies (scenes, tracks, procedural banks) is mjquad.world's.

config       TaskConfig and its defaults (thesis Table 5.1, §4.3)
tracks       TrackBank: several tracks padded and stacked into arrays
observation  the 34-d observation and its variants (§4.1.5), depth pooling
reward       the reward terms of eq. 4.1-4.12
termination  crash, success and time-limit flags
checkpoints  checkpoint store and resets, track sampling, drag randomization (§4.3)
step         the control step both backends call (task_step, begin_episodes)
"""
