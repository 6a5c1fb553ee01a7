"""A policy file (.npz, mjquad.policy) as an ONNX graph, to fly it outside Python's NumPy.

The graph is the whole of `Policy.act`, so a user's loop feeds it the raw observation:

  obs (N, obs_size) float32
    -> Sub(obs_mean) -> Mul(1 / sqrt(obs_var + obs_epsilon)) -> Clip(-obs_clip, obs_clip)
    -> [MatMul(weight) -> Add(bias) -> activation] for every hidden layer
    -> MatMul -> Add (linear last layer) -> Clip(-1, 1) -> Mul(action_scale)
  -> action (N, action_size) float32

The constants are the policy's own float32 arrays (the inverse standard deviation computed the
way Policy does it), so ONNX Runtime reproduces the NumPy inference to float32 rounding.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjquad.fileio import atomic_write
from mjquad.policy import Policy

OPSET = 17
INPUT_NAME = "obs"
OUTPUT_NAME = "action"
# ONNX operator of each activation name of mjquad.policy.ACTIVATIONS.
ONNX_ACTIVATIONS = {"relu": "Relu", "tanh": "Tanh"}


def policy_to_onnx(policy: Policy):
    """The onnx.ModelProto computing `policy.act` for a batch of observations."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    if policy.activation not in ONNX_ACTIVATIONS:
        raise ValueError(f"{policy.source}: field 'activation': {policy.activation!r} has no ONNX "
                         f"operator here (known: {sorted(ONNX_ACTIVATIONS)})")
    initializers = []

    def constant(name: str, value) -> str:
        initializers.append(numpy_helper.from_array(np.asarray(value, dtype=np.float32), name))
        return name

    nodes = []

    def node(op: str, inputs: list, output: str) -> str:
        nodes.append(helper.make_node(op, inputs, [output], name=output))
        return output

    x = node("Sub", [INPUT_NAME, constant("obs_mean", policy.obs_mean)], "obs_centered")
    x = node("Mul", [x, constant("obs_inv_std", policy.obs_inv_std)], "obs_scaled")
    clip = float(policy.obs_clip)
    x = node("Clip", [x, constant("obs_clip_low", -clip), constant("obs_clip_high", clip)],
             "obs_normalized")
    last = len(policy.layers) - 1
    for index, (weight, bias) in enumerate(policy.layers):
        x = node("MatMul", [x, constant(f"layer_{index}/weight", weight)], f"layer_{index}/matmul")
        x = node("Add", [x, constant(f"layer_{index}/bias", bias)], f"layer_{index}/out")
        if index < last:
            x = node(ONNX_ACTIVATIONS[policy.activation], [x], f"layer_{index}/activation")
    x = node("Clip", [x, constant("action_low", -1.0), constant("action_high", 1.0)],
             "action_clipped")
    node("Mul", [x, constant("action_scale", policy.action_scale)], OUTPUT_NAME)

    graph = helper.make_graph(
        nodes, "mjquad_policy",
        inputs=[helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT,
                                              ["batch", policy.obs_size])],
        outputs=[helper.make_tensor_value_info(OUTPUT_NAME, TensorProto.FLOAT,
                                               ["batch", policy.action_size])],
        initializer=initializers)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                              producer_name="mjquad", doc_string=f"policy {policy.source}")
    helper.set_model_props(model, {"source": str(policy.source),
                                   "activation": policy.activation})
    onnx.checker.check_model(model)
    return model


def export_onnx(policy_path, output_path) -> Path:
    """Write the ONNX graph of the policy file `policy_path` to `output_path` (atomically)."""
    model = policy_to_onnx(Policy.load(policy_path))
    output_path = Path(output_path)
    output_path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(output_path, "wb") as stream:
        stream.write(model.SerializeToString())
    return output_path
