"""Periodic, atomic training checkpoints and their validated loading.

A checkpoint is one uncompressed .npz: every leaf of a pytree (parameters, optimizer state,
normalizer, step count, PRNG key) under "tree/<path>", plus "config" (JSON of the trainer config),
"meta" (JSON: format version, trainer, obs/action sizes, env id, env steps). It is written to a
temporary file in the same folder and renamed over the target, so a run killed mid-write leaves
the previous checkpoint intact. Loading checks every field against what the current run expects
and names the file and field of any difference.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import jax
import numpy as np

from mjquad.fileio import UnreadableFileError, read_npz
from mjquad.policy import write_npz_atomic

CHECKPOINT_VERSION = 1
TREE_PREFIX = "tree/"
_NAME = re.compile(r"^ckpt_(\d+)\.npz$")


class CheckpointError(ValueError):
    """A checkpoint cannot be used: unreadable, truncated, or not matching the current run."""


def _leaf_key(path) -> str:
    return TREE_PREFIX + jax.tree_util.keystr(path)


def _json_normalized(value):
    """Round trip through JSON so tuples and lists compare equal."""
    return json.loads(json.dumps(value, sort_keys=True))


def save_checkpoint(path, tree, config: dict, meta: dict) -> Path:
    """Write `tree` (a pytree of host arrays) with config and meta to `path` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {_leaf_key(key_path): np.asarray(leaf) for key_path, leaf in jax.tree_util.tree_flatten_with_path(tree)[0]}
    arrays["config"] = np.array(json.dumps(config, sort_keys=True))
    arrays["meta"] = np.array(json.dumps({"checkpoint_version": CHECKPOINT_VERSION, **meta}, sort_keys=True))
    write_npz_atomic(path, arrays)
    return path


def load_checkpoint(path, template, config: dict, meta: dict, config_may_differ=(), config_defaults=None):
    """Read a checkpoint into the structure of `template` (a pytree of arrays or ShapeDtypeStructs).

    config and meta are what the current run expects; every config field except those named in
    config_may_differ, and every meta field given, must be equal. A field of config_defaults
    ({field: default}) that the stored config lacks (written before the field existed) reads as
    its default. Returns (tree, stored_meta).
    Raises CheckpointError naming the file and the field on any difference or damage.
    """
    path = Path(path)
    try:
        arrays = read_npz(path, "checkpoint .npz file")
    except FileNotFoundError:
        raise CheckpointError(f"{path}: checkpoint file not found") from None
    except (OSError, UnreadableFileError) as error:  # truncated, bit-flipped, not an npz at all
        raise CheckpointError(str(error)) from None

    def read_json(field):
        if field not in arrays:
            raise CheckpointError(f"{path}: field '{field}' is missing")
        try:
            return json.loads(str(arrays[field]))
        except json.JSONDecodeError as error:
            raise CheckpointError(f"{path}: field '{field}' is not valid JSON ({error})") from None

    stored_meta = read_json("meta")
    version = stored_meta.get("checkpoint_version")
    if version != CHECKPOINT_VERSION:
        raise CheckpointError(f"{path}: field 'meta.checkpoint_version' = {version!r}, this version reads {CHECKPOINT_VERSION}")
    for field, expected in meta.items():
        if _json_normalized(stored_meta.get(field)) != _json_normalized(expected):
            raise CheckpointError(
                f"{path}: field 'meta.{field}' = {stored_meta.get(field)!r} does not match this run ({expected!r})"
            )
    stored_config = {**_json_normalized(config_defaults or {}), **read_json("config")}
    expected_config = _json_normalized(config)
    for field in sorted(set(stored_config) | set(expected_config)):
        if field in config_may_differ:
            continue
        if stored_config.get(field) != expected_config.get(field):
            raise CheckpointError(
                f"{path}: field 'config.{field}' = {stored_config.get(field)!r} does not match this run "
                f"({expected_config.get(field)!r}); start a new run or use the checkpoint's config"
            )

    leaves_with_paths, treedef = jax.tree_util.tree_flatten_with_path(template)
    expected_keys = set()
    leaves = []
    for key_path, leaf in leaves_with_paths:
        key = _leaf_key(key_path)
        expected_keys.add(key)
        if key not in arrays:
            raise CheckpointError(f"{path}: field '{key}' is missing")
        value = arrays[key]
        if value.shape != tuple(leaf.shape) or value.dtype != np.dtype(leaf.dtype):
            raise CheckpointError(
                f"{path}: field '{key}' has shape {value.shape} dtype {value.dtype}, "
                f"expected shape {tuple(leaf.shape)} dtype {np.dtype(leaf.dtype)}"
            )
        if np.issubdtype(value.dtype, np.floating) and not np.all(np.isfinite(value)):
            raise CheckpointError(f"{path}: field '{key}' holds non-finite values")
        leaves.append(value)
    unexpected = sorted(key for key in arrays if key.startswith(TREE_PREFIX) and key not in expected_keys)
    if unexpected:
        raise CheckpointError(f"{path}: field '{unexpected[0]}' is not part of this run's state ({len(unexpected)} extra)")
    return jax.tree_util.tree_unflatten(treedef, leaves), stored_meta


class CheckpointFolder:
    """Numbered checkpoints ckpt_<update>.npz in one folder, keeping the newest `keep`."""

    def __init__(self, folder, keep: int = 3):
        self.folder = Path(folder)
        self.keep = keep

    def path_for(self, update_step: int) -> Path:
        return self.folder / f"ckpt_{update_step:010d}.npz"

    def all(self) -> list[Path]:
        if not self.folder.is_dir():
            return []
        found = [(int(m.group(1)), p) for p in self.folder.iterdir() if (m := _NAME.match(p.name))]
        return [p for _, p in sorted(found)]

    def latest(self) -> Path | None:
        paths = self.all()
        return paths[-1] if paths else None

    def save(self, update_step: int, tree, config: dict, meta: dict) -> Path:
        path = save_checkpoint(self.path_for(update_step), tree, config, meta)
        for old in self.all()[: -self.keep]:
            old.unlink(missing_ok=True)
        return path
