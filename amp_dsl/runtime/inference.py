"""Trained policies at run time: the deterministic actor of a policy file, rebuilt in numpy.

Running a skill needs neither torch nor stable-baselines3: the actor of
every algorithm the trainer uses is a few matrix products in float32, with
SB3's activations (Tanh in the on-policy ActorCriticPolicy, ReLU in the
SAC, TD3, DDPG and TQC actors) and its deterministic output (the Gaussian
mean clipped to [-1, 1]; tanh of the mean for SAC and TQC; the TD3/DDPG
actor's own tanh). It equals SB3's `predict(obs, deterministic=True)`
within float32 rounding (a test compares them for every algorithm). An
ONNX export of a policy (`amp-run policy export`) runs in onnxruntime.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from amp_dsl.lang import model as m
from amp_dsl.lang.algorithms import ALGORITHMS, ON_POLICY
from amp_dsl.runtime import policy_file

#: SB3's `clip_mean` of the SAC/TQC actor under gSDE: the mean passes an nn.Hardtanh(-2, 2)
SDE_CLIP_MEAN = 2.0
#: VecNormalize's defaults, which a normalising policy's observations go through: the clip of the
#: normalised observation and the epsilon under the square root of its variance
CLIP_OBS = 10.0
NORMALIZE_EPSILON = 1e-8


def _relu(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, 0.0, out=x)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # the logistic function without overflow in exp


class Lstm:
    """One LSTM layer (PyTorch's gate order: input, forget, cell, output) with its state carried."""

    def __init__(self, tensors: dict, name: str):
        self.w_ih, self.w_hh = tensors[f"{name}.weight_ih_l0"], tensors[f"{name}.weight_hh_l0"]
        self.bias = tensors[f"{name}.bias_ih_l0"] + tensors[f"{name}.bias_hh_l0"]
        self.h = np.zeros(self.w_hh.shape[1], dtype=np.float32)
        self.c = np.zeros_like(self.h)

    def reset(self) -> None:
        self.h[:] = 0.0
        self.c[:] = 0.0

    def __call__(self, x: np.ndarray) -> np.ndarray:
        i, f, g, o = np.split(self.w_ih @ x + self.w_hh @ self.h + self.bias, 4)
        self.c = _sigmoid(f) * self.c + _sigmoid(i) * np.tanh(g)
        self.h = _sigmoid(o) * np.tanh(self.c)
        return self.h


class Actor:
    """Observation (normalised, float32) -> deterministic action in [-1, 1] per learned axis."""

    def __init__(self, algorithm: str, net: list[int], tensors: dict, use_sde: bool):
        hidden, head = policy_file.actor_layers(algorithm, len(net), use_sde)
        self.layers = [(tensors[f"{name}.weight"], tensors[f"{name}.bias"]) for name in hidden]
        self.head = tensors[f"{head}.weight"], tensors[f"{head}.bias"]
        on_policy = ALGORITHMS[algorithm].family == ON_POLICY
        self.activation = np.tanh if on_policy else _relu
        self.lstm = Lstm(tensors, "lstm_actor") if algorithm == "recurrent_ppo" else None
        if on_policy:  # the Gaussian's mean, clipped to the action space as SB3's predict does
            self.output = lambda mean: np.clip(mean, -1.0, 1.0)
        elif algorithm in ("sac", "tqc"):  # the squashed Gaussian's mode
            self.output = (lambda mean: np.tanh(np.clip(mean, -SDE_CLIP_MEAN, SDE_CLIP_MEAN))) if use_sde else np.tanh
        else:  # TD3 and DDPG: the actor network ends in tanh
            self.output = np.tanh

    def reset(self) -> None:
        if self.lstm is not None:
            self.lstm.reset()

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.lstm is not None:
            x = self.lstm(x)
        for weight, bias in self.layers:
            x = self.activation(weight @ x + bias)
        weight, bias = self.head
        return self.output(weight @ x + bias)


class TrainedPolicy:
    """A policy file's deterministic actor for one adaptive primitive, refused unless it fits the primitive."""

    def __init__(self, path: Path, skill: m.Skill, prim: m.Primitive):
        tensors, header = policy_file.load(path, policy_file.fingerprint(skill, prim))
        self.algorithm: str = header["fingerprint"]["algorithm"]  # what it was trained with
        self.mean = tensors.get("normalize.mean")
        self.std = None if self.mean is None else np.sqrt(tensors["normalize.var"] + NORMALIZE_EPSILON)
        self.actor = Actor(self.algorithm, header["fingerprint"]["net"], tensors, header["use_sde"])

    def reset(self) -> None:
        """At every entry of the primitive: a recurrent policy starts from a fresh state."""
        self.actor.reset()

    def act(self, observation: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        obs = observation.astype(np.float32)
        if self.mean is not None:  # VecNormalize's observation transform, in its float64 then float32
            obs = np.clip((obs - self.mean) / self.std, -CLIP_OBS, CLIP_OBS).astype(np.float32)
        return self.actor(obs).astype(float)


class OnnxPolicy:
    """An exported actor (`amp-run policy export P -o OUT.onnx`) in onnxruntime: the normalisation is inside
    the model, the header (with the fingerprint) in its metadata, refused unless it fits the primitive."""

    def __init__(self, path: Path, skill: m.Skill, prim: m.Primitive):
        try:
            import onnxruntime
        except ImportError:
            raise policy_file.PolicyFileError(f"{path}: an ONNX policy runs in onnxruntime, which is not installed: "
                                              "pip install onnxruntime")
        policy_file.check_readable(path)
        try:
            self.session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
            raw = self.session.get_modelmeta().custom_metadata_map["amp_dsl_header"]
        except Exception as error:  # onnxruntime's own errors for a file that is not a model
            raise policy_file.PolicyFileError(f"{path}: not an ONNX policy exported by amp-run policy export "
                                              f"({type(error).__name__})")
        header = policy_file.validated_header(path, {"header": raw})
        fp = header["fingerprint"]
        policy_file.compare(path, fp, policy_file.fingerprint(skill, prim))
        self.algorithm: str = fp["algorithm"]
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        shapes = [tuple(i.shape) for i in inputs], [tuple(o.shape) for o in outputs]
        if ([i.name for i in inputs] != ["observation"] or len(outputs) != 1 or shapes[0][0][1:] != (len(fp["observe"]),)
                or shapes[1][0][1:] != (len(fp["learned_axes"]),)):
            raise policy_file.PolicyFileError(f"{path}: its graph takes {shapes[0]} and gives {shapes[1]}, not the "
                                              f"`observation` of {len(fp['observe'])} and one action of "
                                              f"{len(fp['learned_axes'])} its header describes; export it again")
        try:
            action = self.act(np.zeros(len(fp["observe"])), None)
        except Exception as error:  # onnxruntime's errors for a graph of other types or a fixed batch size
            first = (str(error).strip() or type(error).__name__).splitlines()[0]
            raise policy_file.PolicyFileError(f"{path}: its graph does not run on one float observation ({first}); "
                                              "export it again")
        if np.shape(action) != (len(fp["learned_axes"]),) or not np.all(np.isfinite(action)):
            raise policy_file.PolicyFileError(f"{path}: its actor gives actions that are not {len(fp['learned_axes'])} "
                                              "finite numbers; export it again")

    def reset(self) -> None:
        pass

    def act(self, observation: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return self.session.run(None, {"observation": observation.astype(np.float32)[None]})[0][0].astype(float)
