"""The RL algorithms a `learn` block may name and their constructor arguments.

The table is generated from `inspect.signature` of the stable-baselines3 and
sb3-contrib classes (run `python -m amp_dsl.lang.algorithms` to print it anew)
so that checking a skill never imports torch; a test compares it with the
installed libraries.
"""

from __future__ import annotations

from dataclasses import dataclass

#: constructor arguments the project sets itself, never from `hyper`
PROJECT_SET = frozenset({
    "self", "policy", "env", "action_noise", "tensorboard_log", "policy_kwargs", "verbose",
    "seed", "device", "_init_setup_model", "replay_buffer_class", "rollout_buffer_class",
    "replay_buffer_kwargs", "rollout_buffer_kwargs",
})

#: the project's own `hyper` keys: hidden layers and observation/reward normalisation
PROJECT_KEYS = frozenset({"net", "normalize"})

ON_POLICY = "on-policy"
OFF_POLICY = "off-policy"
#: quantiles per critic of sb3-contrib's TQC (its default, which the project keeps)
TQC_QUANTILES = 25


@dataclass(frozen=True)
class Algorithm:
    module: str
    class_name: str
    family: str
    arguments: frozenset[str]

    @property
    def hyperparameters(self) -> frozenset[str]:
        return self.arguments | PROJECT_KEYS


ALGORITHMS: dict[str, Algorithm] = {
    "ppo": Algorithm("stable_baselines3", "PPO", ON_POLICY, frozenset({
        "learning_rate",
        "n_steps",
        "batch_size",
        "n_epochs",
        "gamma",
        "gae_lambda",
        "clip_range",
        "clip_range_vf",
        "normalize_advantage",
        "ent_coef",
        "vf_coef",
        "max_grad_norm",
        "use_sde",
        "sde_sample_freq",
        "target_kl",
        "stats_window_size",
    })),
    "sac": Algorithm("stable_baselines3", "SAC", OFF_POLICY, frozenset({
        "learning_rate",
        "buffer_size",
        "learning_starts",
        "batch_size",
        "tau",
        "gamma",
        "train_freq",
        "gradient_steps",
        "optimize_memory_usage",
        "n_steps",
        "ent_coef",
        "target_update_interval",
        "target_entropy",
        "use_sde",
        "sde_sample_freq",
        "use_sde_at_warmup",
        "stats_window_size",
    })),
    "td3": Algorithm("stable_baselines3", "TD3", OFF_POLICY, frozenset({
        "learning_rate",
        "buffer_size",
        "learning_starts",
        "batch_size",
        "tau",
        "gamma",
        "train_freq",
        "gradient_steps",
        "optimize_memory_usage",
        "n_steps",
        "policy_delay",
        "target_policy_noise",
        "target_noise_clip",
        "stats_window_size",
    })),
    "ddpg": Algorithm("stable_baselines3", "DDPG", OFF_POLICY, frozenset({
        "learning_rate",
        "buffer_size",
        "learning_starts",
        "batch_size",
        "tau",
        "gamma",
        "train_freq",
        "gradient_steps",
        "optimize_memory_usage",
        "n_steps",
    })),
    "a2c": Algorithm("stable_baselines3", "A2C", ON_POLICY, frozenset({
        "learning_rate",
        "n_steps",
        "gamma",
        "gae_lambda",
        "ent_coef",
        "vf_coef",
        "max_grad_norm",
        "rms_prop_eps",
        "use_rms_prop",
        "use_sde",
        "sde_sample_freq",
        "normalize_advantage",
        "stats_window_size",
    })),
    "recurrent_ppo": Algorithm("sb3_contrib", "RecurrentPPO", ON_POLICY, frozenset({
        "learning_rate",
        "n_steps",
        "batch_size",
        "n_epochs",
        "gamma",
        "gae_lambda",
        "clip_range",
        "clip_range_vf",
        "normalize_advantage",
        "ent_coef",
        "vf_coef",
        "max_grad_norm",
        "use_sde",
        "sde_sample_freq",
        "target_kl",
        "stats_window_size",
    })),
    "tqc": Algorithm("sb3_contrib", "TQC", OFF_POLICY, frozenset({
        "learning_rate",
        "buffer_size",
        "learning_starts",
        "batch_size",
        "tau",
        "gamma",
        "train_freq",
        "gradient_steps",
        "optimize_memory_usage",
        "n_steps",
        "ent_coef",
        "target_update_interval",
        "target_entropy",
        "top_quantiles_to_drop_per_net",
        "use_sde",
        "sde_sample_freq",
        "use_sde_at_warmup",
        "stats_window_size",
    })),
}


def signature_arguments(algorithm: Algorithm) -> frozenset[str]:
    """The installed class's constructor arguments minus those the project sets."""
    import importlib
    import inspect

    cls = getattr(importlib.import_module(algorithm.module), algorithm.class_name)
    return frozenset(inspect.signature(cls.__init__).parameters) - PROJECT_SET


if __name__ == "__main__":  # pragma: no cover - regeneration aid
    for key, algorithm in ALGORITHMS.items():
        print(key, sorted(signature_arguments(algorithm)))
