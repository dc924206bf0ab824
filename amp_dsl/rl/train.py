"""Training adaptive primitives with stable-baselines3 (with `noise`, the only modules that import SB3).

The budget is counted in episodes of the adaptive primitive (a caller may
bound environment steps too). A checkpoint (SB3's own format, for resuming
only; an off-policy learner's replay buffer beside it, `replay`) is written
at least every 10% of the budget and on Ctrl-C or SIGTERM; the trained
policy is written as a policy file (weights and a JSON header, see
`policy_file`). Every file is written through `amp_dsl.files`, and a signal
never interrupts a write.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import importlib
import json
import math
import multiprocessing
import os
import signal
import threading
import time
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

import gymnasium
import numpy as np

from amp_dsl import files
from amp_dsl.lang import model as m
from amp_dsl.lang.algorithms import ALGORITHMS, OFF_POLICY, ON_POLICY
from amp_dsl.lang.hyperparameters import HYPERPARAMETERS, Value as Hyper, fingerprint_refusal
from amp_dsl.rl import replay
from amp_dsl.rl.curriculum import Curriculum
from amp_dsl.rl.env import AdaptivePrimitiveEnv, NotFinite, load_skill
from amp_dsl.runtime import fingerprints, policy_file
from amp_dsl.runtime.policy import choose_primitive, policy_path

#: initial log standard deviation of the Gaussian policies of the on-policy learners: about 0.14 of
#: a learned axis's half-range (SB3's default, 0, explores across the whole range at every decision,
#: a random shake of the tool; rl-baselines3-zoo uses -2 for its PyBullet robot tasks)
INITIAL_LOG_STD = -2.0
INTEGER_HYPERPARAMETERS = {"n_steps", "batch_size", "n_epochs", "buffer_size", "learning_starts", "train_freq",
                           "gradient_steps", "target_update_interval", "policy_delay", "sde_sample_freq",
                           "stats_window_size", "top_quantiles_to_drop_per_net"}


class TrainingError(Exception):
    """Training that cannot start as asked (a usage problem: exit 2 at the command line)."""


@dataclass
class TrainResult:
    primitive: str
    episodes: int
    env_steps: int
    wall_s: float
    final_success_rate: float
    policy: Optional[str]  #: None when an interrupted run learned nothing and wrote no policy
    interrupted: bool = False
    curve: list[dict] = field(default_factory=list)
    previous: Optional[str] = None  #: where the policy file that this one replaced was kept

    def as_json(self) -> dict:
        return {"primitive": self.primitive, "episodes": self.episodes, "env_steps": self.env_steps,
                "wall_s": round(self.wall_s, 3), "final_success_rate": self.final_success_rate,
                "policy": self.policy, "previous": self.previous} | ({"interrupted": True} if self.interrupted else {})


def algorithm_class(name: str):
    spec = ALGORITHMS[name]
    return getattr(importlib.import_module(spec.module), spec.class_name)


def _arguments(prim: m.Primitive, algorithm: str, n_actions: int) -> dict:
    learn = prim.learn
    kwargs = {k: (int(v) if k in INTEGER_HYPERPARAMETERS and isinstance(v, float) else v)
              for k, v in learn.hyper.items()}
    policy_kwargs: dict = {"net_arch": list(learn.net)}
    if ALGORITHMS[algorithm].family == ON_POLICY:
        policy_kwargs["log_std_init"] = INITIAL_LOG_STD
    if ALGORITHMS[algorithm].family == OFF_POLICY and learn.noise is not None:
        from stable_baselines3.common.noise import (
            NormalActionNoise,
            OrnsteinUhlenbeckActionNoise,
        )

        from amp_dsl.rl.noise import ScheduledNoise

        mean, sigma = np.zeros(n_actions), learn.noise.std * np.ones(n_actions)
        # theta and sigma per decision, as DDPG's paper and its extraction study give them: x += -theta x +
        # sigma N(0, 1). SB3's default dt of 0.01 would make theta = 0.15 a drift over 667 decisions.
        noise = (NormalActionNoise(mean, sigma) if learn.noise.kind == "gaussian"
                 else OrnsteinUhlenbeckActionNoise(mean, sigma, theta=learn.noise.theta, dt=1.0))
        kwargs["action_noise"] = ScheduledNoise(noise, learn.noise)
    return {"policy_kwargs": policy_kwargs, **kwargs}


#: environment processes per CPU core that `train` starts at most
ENVS_PER_CORE = 4


def max_environments() -> int:
    """The most training environments (one process each) worth starting on this machine."""
    return ENVS_PER_CORE * (os.cpu_count() or 1)


def train(skill_path: Path, primitive: Optional[str] = None, algorithm: Optional[str] = None,
          episodes: Optional[int] = None, envs: int = 1, seed: int = 0, out: Optional[Path] = None,
          resume: bool = False, overrides: Optional[dict[str, str]] = None,
          progress: Optional[Callable[[int, int, float, float], None]] = None,
          steps: Optional[int] = None, hyper: Optional[dict[str, Hyper]] = None,
          note: Optional[Callable[[str], None]] = None) -> TrainResult:
    """Train one adaptive primitive; `progress(done, total, success_rate_of_last_20, mean_reward)`.

    `steps` bounds the run by environment steps as well as by episodes (a paper's protocol that
    counts steps: pass a large `episodes`); it is checkpointed at every tenth of those steps too.
    `hyper` replaces or adds learn-block hyperparameters (a sweep's grid), checked as the checker does.
    `note(text)` hears, before training starts, that the budget is too small for the algorithm to
    update its policy even once.

    Without `episodes` and `algorithm`, a resumed run continues to the budget and with the algorithm
    of the run it resumes. Raises TrainingError (or WriteError) before any training for what would
    fail or replace a file that is not the policy's."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import VecNormalize

    from amp_dsl.rl.noise import advance as advance_noise

    if envs > (most := max_environments()):
        raise TrainingError(f"--envs {envs}: at most {most} environments here ({ENVS_PER_CORE} processes per CPU "
                            "core); more would only share the cores")
    torch.set_num_threads(1)
    skill = load_skill(skill_path, overrides)
    instance = choose_primitive(skill, primitive)
    prim = instance.primitive
    learn = prim.learn
    target = policy_path(skill, instance)
    if out:
        target = out / target.name
    work = (out or target.parent) / f"{skill.name}.{instance.name}.training"
    _check_outputs(skill, out, target, work)
    checkpoint, state_file, statistics_file = work / "checkpoint.zip", work / "state.json", work / "normalize.npz"
    replay_file = work / "replay.npz"
    state = _resumed_state(work, algorithm) if resume else {"episodes": 0, "curve": [], "spread": None}
    trained_for, interface = state.get("fingerprint"), policy_file.fingerprint(skill, prim)
    # the network and its inputs' normalisation too: the checkpoint's model goes on training as it was built
    resumable = (*fingerprints.INTERFACE, "net", "normalize")
    if trained_for is not None and (changed := fingerprints.differences(trained_for, interface, resumable)):
        raise TrainingError(f"--resume: the checkpoint in {work} was trained for a different `{instance.name}` "
                            f"({changed}); train without --resume to start afresh")
    algorithm = algorithm or state.get("algorithm") or learn.algorithm
    budget = episodes or state.get("budget") or learn.episodes
    if resume and budget <= state["episodes"]:
        given = f" --episodes {episodes}" if episodes else ""
        raise TrainingError(f"--resume{given}: the checkpoint in {work} has trained {state['episodes']} episodes of "
                            f"a budget of {budget}; give --episodes above {state['episodes']} (the budget counts the "
                            "episodes already trained)")
    state |= {"algorithm": algorithm, "budget": budget, "fingerprint": interface}
    if not resume and algorithm != learn.algorithm:
        _check_hyperparameters(learn, algorithm)
    if hyper:
        learn = _with_hyperparameters(learn, algorithm, hyper)
        prim = prim.model_copy(update={"learn": learn})
        instance = dataclasses.replace(instance, primitive=prim)
    # a finished policy is kept whichever run replaces it: a resumed one too, when the run it resumes wrote
    # no policy (interrupted or failed before its first update), so that the file there is another run's
    previous = policy_file.kept_previous(target) if policy_file.finished(target) else None
    if not resume and note is not None and (unfinished := _unfinished_run(work)) is not None:
        note(f"this fresh run replaces the checkpoint in {work} of an interrupted run ({unfinished}); `--resume` "
             "would have continued it")

    stop = _Stop()
    with stop.installed():
        vec, said = _environments(skill, instance, envs, seed, overrides)
        try:
            cls = algorithm_class(algorithm)
            arguments = _arguments(prim, algorithm, len(prim.learned_axes))
            try:
                with warnings.catch_warnings(record=True) as warned:  # SB3's remarks on settings: a note each
                    warnings.simplefilter("always")
                    model = cls(policy_file.policy_class(algorithm), vec, seed=seed, verbose=0, device="cpu",
                                **arguments)
                for warning in warned:
                    if note is not None and issubclass(warning.category, UserWarning):
                        note(f"{cls.__name__}: " + " ".join(str(warning.message).split("\n")[0].split()))
            except (AssertionError, ValueError) as error:  # SB3's checks of settings taken together
                reason = (str(error).strip() or type(error).__name__).splitlines()[0]
                raise TrainingError(f"`{instance.name}`: {cls.__name__} refuses the learn block's settings with "
                                    f"{envs} environment{'s' * (envs > 1)}: {reason}")
            if resume:
                fresh, model = model, _resumed_model(model, vec, checkpoint, statistics_file)
                if bool(getattr(model, "use_sde", False)) != bool(getattr(fresh, "use_sde", False)):
                    raise TrainingError(f"--resume: the checkpoint in {work} was trained with use_sde = "
                                        f"{str(bool(model.use_sde)).lower()}, the learn block now says otherwise; "
                                        "train without --resume to start afresh")
                model.set_random_seed(_episode_stream(seed, state["episodes"]))  # loading re-seeds with `seed`
                if note is not None and (kept := _kept_settings(model, fresh, learn)):
                    note(f"--resume: the checkpoint keeps {kept}; train without --resume for the new values")
                if ALGORITHMS[algorithm].family != ON_POLICY:
                    _resumed_replay(model, fresh, replay_file, note)
        except BaseException:
            vec.close()
            raise
        work.mkdir(parents=True, exist_ok=True)  # once the settings are known to train
        left = first_update_missed(model, (budget - state["episodes"]) * learn.horizon, algorithm,
                                   budget - state["episodes"])
        if left is not None and note is not None:
            note(left)
        curriculum = Curriculum(learn.curriculum, state.get("spread")) if learn.curriculum is not None else None
        if curriculum is not None:
            vec.env_method("set_spread", curriculum.target, curriculum.spread)
        every = max(1, math.ceil(budget / 10))
        every_steps = max(1, math.ceil(steps / 10)) if steps is not None else None
        next_steps = [every_steps]   # a step budget checkpoints at every 10% of its steps too

        def save_checkpoint() -> None:
            """The three files together: none replaces its previous version before all are written."""
            with stop.holding(), files.writing_together() as staged:
                with files.replacing(checkpoint, together=staged) as temporary:
                    model.save(temporary)
                if isinstance(vec, VecNormalize):
                    with files.open_replacing(statistics_file, "wb", staged) as handle:
                        np.savez(handle, **{f"{name}_{key}": getattr(rms, key) for name, rms in _running_statistics(vec)
                                            for key in ("mean", "var", "count")})
                if getattr(model, "replay_buffer", None) is not None:
                    with files.open_replacing(replay_file, "wb", staged) as handle:
                        replay.save(handle, model.replay_buffer)
                files.write_text(state_file, json.dumps(state), staged)

        class Budget(BaseCallback):
            def _on_step(self) -> bool:
                if learn.noise is not None and model.action_noise is not None:
                    advance_noise(model.action_noise, self.num_timesteps)
                for info in self.locals["infos"]:
                    episode = info.get("episode")
                    if episode is None or state["episodes"] >= budget:
                        continue
                    state["episodes"] += 1
                    success = bool(info.get("is_success", False))
                    row = {"episode": state["episodes"], "reward": float(episode["r"]), "length": int(episode["l"]),
                           "success": success}
                    if curriculum is not None:
                        row["spread"] = curriculum.spread
                        moved = curriculum.record(success)
                        if moved is not None:
                            state["spread"] = moved
                            self.training_env.env_method("set_spread", curriculum.target, moved)
                    state["curve"].append(row)
                    if state["episodes"] % every == 0 or (every_steps and model.num_timesteps >= next_steps[0]):
                        save_checkpoint()
                        if every_steps:
                            next_steps[0] = (model.num_timesteps // every_steps + 1) * every_steps
                    if progress is not None:
                        recent = state["curve"][-20:]
                        progress(state["episodes"], budget, sum(r["success"] for r in recent) / len(recent),
                                 sum(r["reward"] for r in recent) / len(recent))
                return state["episodes"] < budget and not stop.received and not out_of_steps()

        def out_of_steps() -> bool:
            return steps is not None and model.num_timesteps >= steps

        model.set_logger(Logger(folder=None, output_formats=[]))  # else SB3 makes an empty folder in the temp dir
        start = time.perf_counter()
        try:
            if state["episodes"] < budget and not out_of_steps():
                model.learn(total_timesteps=10**9, callback=Budget(), reset_num_timesteps=not resume)
        except KeyboardInterrupt:
            pass
        except NotFinite as error:  # one environment, in this process
            vec.close()
            raise TrainingError(f"{error}; training stopped") from None
        except (EOFError, ConnectionError) as error:  # the pipe to an environment's process broke
            with contextlib.suppress(Exception):
                vec.close()
            if said is not None and not said.empty():  # the process ended on a value of the skill's
                raise TrainingError(f"{said.get()}; training stopped") from None
            if envs == 1:
                raise
            raise TrainingError(f"--envs {envs}: an environment's process ended during training "
                                f"({type(error).__name__}: killed, or out of memory?); `--resume` continues from "
                                "the last checkpoint") from None
        except BaseException:
            vec.close()
            raise
        wall = time.perf_counter() - start
        interrupted = state["episodes"] < budget and not out_of_steps()
        untrained = never_updated(model, algorithm)
        learned = not (interrupted and untrained is not None)  # else the policy file stays as it was
        if not learned and note is not None:
            note(f"interrupted before {algorithm} updated its policy: no policy was written (a policy file at "
                 f"{target} is as it was); `--resume` continues from the checkpoint")
        elif untrained is not None and note is not None and left is None:
            note(untrained)
        with stop.holding():  # a Ctrl-C or SIGTERM now waits until the checkpoint and the policy are whole
            try:
                save_checkpoint()
            finally:
                vec.close()
            if learned:
                tensors = dict(model.policy.state_dict())
                header = policy_file.header(skill, prim, algorithm, bool(model.use_sde), state["episodes"], seed)
                if interrupted:
                    header[policy_file.INTERRUPTED] = True  # not kept by a later fresh run (`policy_file.finished`)
                if isinstance(vec, VecNormalize):
                    tensors["normalize.mean"] = torch.as_tensor(vec.obs_rms.mean, dtype=torch.float64)
                    tensors["normalize.var"] = torch.as_tensor(vec.obs_rms.var, dtype=torch.float64)
                if previous is not None:
                    files.copy(target, previous)
                policy_file.save(target, tensors, header)
            try:
                _write_curve(work, state["curve"], f"{skill.name}: {instance.name} ({algorithm})")
            except files.WriteError as error:  # after the policy: say that it is there
                written = f"the policy was written to {target}" if learned else "no policy was written"
                raise files.WriteError(f"{error}; {written}") from None
    recent = state["curve"][-20:]
    return TrainResult(instance.name, state["episodes"], int(model.num_timesteps), wall,
                       sum(r["success"] for r in recent) / len(recent) if recent else 0.0,
                       str(target) if learned else None, interrupted, state["curve"],
                       None if previous is None or not learned else str(previous))


def _unfinished_run(work: Path) -> Optional[str]:
    """`N of M episodes` if `work` holds the checkpoint of a run interrupted before its budget."""
    try:
        state = _resumed_state(work, None)
    except TrainingError:
        return None
    budget = state.get("budget")
    if isinstance(budget, int) and state["episodes"] < budget:
        return f"{state['episodes']} of {budget} episodes"
    return None


def _first_update(model, algorithm: str) -> tuple[int, str, str]:
    """(environment steps before the first update, when that is, the hyperparameter that sets it), by SB3's
    rules: on-policy algorithms update after each whole rollout of `n_steps` per environment, off-policy
    ones start after `learning_starts` steps."""
    if ALGORITHMS[algorithm].family == ON_POLICY:
        when = f"a whole rollout of n_steps = {model.n_steps} steps" + (
            f" in each of its {model.n_envs} environments" if model.n_envs > 1 else "")
        return model.n_steps * model.n_envs, when, "n_steps"
    return model.learning_starts + 1, f"learning_starts = {model.learning_starts} steps", "learning_starts"


def first_update_missed(model, most_steps: int, algorithm: str, budget: int) -> Optional[str]:
    """Why a budget of at most `most_steps` environment steps trains nothing, or None if it may update."""
    first, when, knob = _first_update(model, algorithm)
    if ALGORITHMS[algorithm].family != ON_POLICY:
        # `learning_starts` counts the whole training's steps: a resumed run with its replay buffer goes on
        # updating, one whose buffer is refilled waits its `learning_starts` again (`_resumed_replay`)
        first -= model.num_timesteps
        when = f"learning_starts = {first - 1} steps" + (" (its replay buffer is refilled)" if model.num_timesteps
                                                          else "")
    if most_steps >= first:
        return None
    return (f"{budget} episodes to train are at most {most_steps} environment steps, but {algorithm} first "
            f"updates its policy after {when}: this run will not learn; give more episodes or a smaller "
            f"{knob} in `hyper`")


def never_updated(model, algorithm: str) -> Optional[str]:
    """After training: that the policy written is the untrained one, if no update ever ran."""
    if getattr(model, "_n_updates", 1) > 0:
        return None
    first, when, knob = _first_update(model, algorithm)
    return (f"the policy was never updated: {algorithm} first updates after {when}, and the "
            f"{model.num_timesteps} environment steps taken did not complete that (a rollout cut short by an "
            f"interruption is not learned from); the policy written is the untrained one (give more episodes "
            f"or a smaller {knob})")


def _episode_stream(seed: int, done: int) -> int:
    """The seed of environments and exploration: `seed` for a fresh run; for a run resumed after `done`
    episodes a stream of its own, so that it goes on to new episodes instead of replaying the first ones."""
    if done == 0:
        return seed
    return int(np.random.SeedSequence([seed, done]).generate_state(1)[0] % 2**31)


def _end_together(processes: list) -> None:
    """When one environment process ends (killed, out of memory), end the others: each was forked with the
    pipes of the workers forked after it still open, so a dead worker's pipe stays open in a sibling and the
    trainer would wait on it forever; with all of them gone it reads the end of the pipe (`train` then says
    so in one line). Watched from a thread, every half second, until one has ended."""
    def watch() -> None:
        while all(p.exitcode is None for p in processes):
            time.sleep(0.5)
        for process in processes:
            if process.exitcode is None:
                process.kill()

    threading.Thread(target=watch, name="environment processes", daemon=True).start()


class _SaysNotFinite(gymnasium.Wrapper):
    """In an environment's own process: a value of the skill's that is not finite is said to the trainer
    (`said`, a queue), which says it in one line, and the process ends quietly. SB3's worker would print a
    traceback and leave the trainer only a broken pipe."""

    def __init__(self, env, said) -> None:
        super().__init__(env)
        self.said = said

    def reset(self, **kwargs):
        return self._saying(self.env.reset, **kwargs)

    def step(self, action):
        return self._saying(self.env.step, action)

    def _saying(self, call, *args, **kwargs):
        try:
            return call(*args, **kwargs)
        except NotFinite as error:
            self.said.put(str(error))
            os._exit(1)


def _environments(skill: m.Skill, instance, envs: int, seed: int, overrides: Optional[dict[str, str]]):
    """The training environments (one process each when `envs` > 1), seeded, normalised if the learn
    block says so (reward normalisation scales by the discounted return), and the queue on which their
    processes say a value that is not finite (None with one environment: it raises here)."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import (
        DummyVecEnv,
        SubprocVecEnv,
        VecNormalize,
    )

    trainer = os.getpid()
    said = multiprocessing.get_context("fork").SimpleQueue() if envs > 1 else None

    def make(rank: int):
        def build():
            env = Monitor(AdaptivePrimitiveEnv(Path(skill.file), instance.name, overrides=overrides),
                          info_keywords=("is_success",))
            if os.getpid() == trainer:
                return env
            for number in _Stop.SIGNALS:  # an environment's own process leaves Ctrl-C and SIGTERM to the trainer
                signal.signal(number, signal.SIG_IGN)
            return _SaysNotFinite(env, said)
        return build

    vec = (SubprocVecEnv([make(k) for k in range(envs)], start_method="fork") if envs > 1
           else DummyVecEnv([make(0)]))
    if envs > 1:
        _end_together(vec.processes)
    vec.seed(seed)
    learn = instance.primitive.learn
    if learn.normalize:
        vec = VecNormalize(vec, gamma=float(learn.hyper.get("gamma", 0.99)))
    return vec, said


def _running_statistics(vec):
    """(name, running mean/variance) of a VecNormalize: observations and discounted returns."""
    return (("obs", vec.obs_rms), ("ret", vec.ret_rms))


class _Stop:
    """SIGINT and SIGTERM while training. A signal stops learning at the next environment step (the
    callback asks `received`), so that it lands neither in an update nor in a file being written;
    while files are written (`holding`) signals are only counted. A third signal during learning
    raises KeyboardInterrupt, for a step that does not return."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.received = 0
        self.holds = 0

    def __call__(self, signum, frame):
        self.received += 1
        if self.holds == 0 and self.received >= 3:
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def installed(self):
        if threading.current_thread() is not threading.main_thread():  # only the main thread has signals
            yield
            return
        previous = {number: signal.signal(number, self) for number in self.SIGNALS}
        try:
            yield
        finally:
            for number, handler in previous.items():
                signal.signal(number, signal.SIG_DFL if handler is None else handler)  # None: not set from Python

    @contextlib.contextmanager
    def holding(self):
        self.holds += 1
        try:
            yield
        finally:
            self.holds -= 1


#: the files a training keeps in its `.training` folder
TRAINING_FILES = ("checkpoint.zip", "state.json", "normalize.npz", "replay.npz", "learning_curve.csv",
                  "learning_curve.png")


def _check_outputs(skill: m.Skill, out: Optional[Path], target: Path, work: Path) -> None:
    """Refuse, before training, a policy path or folder that would fail or replace another kind of file."""
    if out is not None and out.exists() and not out.is_dir():
        raise TrainingError(f"--out {out}: is a file; name a folder (it is created if missing)")
    where = "--out" if out is not None else "the learn block's `policy`"
    if target.suffix == ".mpnet" or _same_file(target, Path(skill.file)):
        raise TrainingError(f"{target}: the policy would replace a skill file; give {where} a path "
                            "ending in .safetensors")
    if target.is_dir():
        raise TrainingError(f"{target}: the policy path is a folder; give {where} a file name")
    if target.exists() and not policy_file.is_policy_file(target):
        raise TrainingError(f"{target}: exists and is not a policy file; move it away or give {where} another path")
    if (problem := policy_file.unkeepable(target)) is not None:
        raise TrainingError(problem)
    try:
        files.check_writable(target, folders=True)
        files.check_folder(work)
    except files.WriteError as error:
        raise TrainingError(str(error))
    for name in TRAINING_FILES:  # a late write failing would leave the set of checkpoint files mixed
        if (work / name).is_dir():
            raise TrainingError(f"{work / name}: is a folder where training keeps a file; move it away")


def _same_file(a: Path, b: Path) -> bool:
    return a.exists() and b.exists() and os.path.samefile(a, b)


#: hyperparameters whose meaning follows the algorithm's family (SB3 names both `n_steps`)
FAMILY_MEANINGS = {"n_steps": {ON_POLICY: "rollout length", OFF_POLICY: "its n-step return"}}


def _check_hyperparameters(learn: m.Learn, algorithm: str) -> None:
    """`--algo` with a learn block written for another algorithm: its hyperparameters must fit (every one that
    does not is named at once)."""
    problems = []
    foreign = sorted(set(learn.hyper) - ALGORITHMS[algorithm].hyperparameters)
    if foreign:
        problems.append(f"{algorithm} takes no {', '.join(foreign)} (the learn block's hyperparameters for "
                        f"{learn.algorithm})")
    family, own = ALGORITHMS[algorithm].family, ALGORITHMS[learn.algorithm].family
    for name in sorted(set(learn.hyper) & FAMILY_MEANINGS.keys()) if family != own else []:
        problems.append(f"the learn block's {name} is {learn.algorithm}'s {FAMILY_MEANINGS[name][own]}, and "
                        f"{algorithm} would take it as {FAMILY_MEANINGS[name][family]}")
    if learn.noise is not None and ALGORITHMS[algorithm].family == ON_POLICY:
        problems.append(f"the learn block's `noise` is action noise for off-policy algorithms, and {algorithm} "
                        "explores with its own policy's spread")
    if problems:
        raise TrainingError(f"--algo {algorithm}: " + "; ".join(problems) + f"; remove them or train with --algo "
                            f"{learn.algorithm}")


def _with_hyperparameters(learn: m.Learn, algorithm: str, hyper: dict[str, Hyper]) -> m.Learn:
    """The learn block with `hyper` in place of its own entries, each refused as the checker's E041 would."""
    for name, value in hyper.items():
        if (refusal := fingerprint_refusal(name)) is not None:
            raise TrainingError(f"{name}: {refusal}")
        if name not in ALGORITHMS[algorithm].arguments:
            raise TrainingError(f"{name}: {algorithm} takes no such hyperparameter (it takes "
                                f"{', '.join(sorted(ALGORITHMS[algorithm].arguments))})")
        if not (accepted := HYPERPARAMETERS[algorithm][name]).accepts(value):
            shown = f"{value:g}" if isinstance(value, float) else value
            raise TrainingError(f"{name} = {shown}: {ALGORITHMS[algorithm].class_name} takes {accepted.describe()}")
    return learn.model_copy(update={"hyper": learn.hyper | hyper})


def _resumed_state(work: Path, algorithm: Optional[str]) -> dict:
    """The state of the run to resume, refused unless its checkpoint is whole and fits `algorithm`."""
    checkpoint, state_file = work / "checkpoint.zip", work / "state.json"
    if not checkpoint.is_file() or not state_file.is_file():
        raise TrainingError(f"--resume: no checkpoint in {work}; train without --resume to start afresh")
    try:
        state = json.loads(state_file.read_text(encoding="utf-8"))
        if not isinstance(state, dict) or not isinstance(state.get("episodes"), int) or state["episodes"] < 0 \
                or not isinstance(state.get("curve"), list):
            raise ValueError("state.json is not a training state")
        with zipfile.ZipFile(checkpoint) as archive:
            damaged = archive.testzip()
        if damaged is not None:
            raise ValueError(f"{damaged} in checkpoint.zip is damaged")
    except (OSError, ValueError, zipfile.BadZipFile) as error:
        raise TrainingError(f"--resume: the checkpoint in {work} cannot be read ({error}); train without "
                            "--resume to start afresh")
    trained = state.get("algorithm")
    if algorithm is not None and trained is not None and algorithm != trained:
        raise TrainingError(f"--resume --algo {algorithm}: the checkpoint in {work} was trained with {trained}; "
                            f"resume without --algo, or train afresh with --algo {algorithm}")
    return state


def _kept_settings(model, fresh, learn: m.Learn) -> str:
    """The learn block's hyperparameters whose values a resumed model keeps from its checkpoint where they
    differ from the block's now (SB3's `load` restores a model's settings from the checkpoint and rebuilds
    its learning-rate schedule from them), as `name = kept (the learn block: new)`, or "" if none."""
    kept = []
    for name in learn.hyper:
        old, new = getattr(model, name, None), getattr(fresh, name, None)
        numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (old, new))
        if numbers and old != new:
            kept.append(f"{name} = {old:g} (the learn block: {new:g})")
    return ", ".join(kept)


def _resumed_model(fresh, vec, checkpoint: Path, statistics_file: Path):
    """The checkpoint's model on `vec`, with the normalisation statistics saved beside it, loaded without
    unpickling anything: SB3 keeps the Python objects of a model (its spaces, schedules, noise) as
    cloudpickle in the zip's `data`, and each of them is taken from `fresh`, the model a new training
    builds, instead; the checkpoint gives the weights (`torch.load(weights_only=True)`) and the counters."""
    from stable_baselines3.common.vec_env import VecNormalize

    try:
        with zipfile.ZipFile(checkpoint) as archive:
            data = json.loads(archive.read("data"))
        pickled = [key for key, value in data.items() if isinstance(value, dict) and ":serialized:" in value]
        foreign = [key for key in pickled if not hasattr(fresh, key)]
        if foreign:
            raise ValueError(f"it holds Python objects a training does not write: {', '.join(foreign)}")
        if isinstance(vec, VecNormalize):
            with np.load(statistics_file, allow_pickle=False) as stats:
                for name, rms in _running_statistics(vec):
                    mean, var, count = stats[f"{name}_mean"], stats[f"{name}_var"], float(stats[f"{name}_count"])
                    if mean.shape != np.shape(rms.mean) or var.shape != np.shape(rms.var):
                        raise ValueError(f"its {name} statistics have {mean.size} entries, this skill's "
                                         f"{np.size(rms.mean)}")
                    if not (np.isfinite(mean).all() and np.isfinite(var).all() and (var >= 0).all() and count > 0):
                        raise ValueError(f"its {name} statistics are not finite, or not a variance")
                    rms.mean, rms.var, rms.count = mean, var, count
        return type(fresh).load(checkpoint, env=vec, device="cpu",
                                custom_objects={key: getattr(fresh, key) for key in pickled})
    except Exception as error:  # SB3 and numpy raise many kinds for a file that does not fit
        first = (str(error).strip() or type(error).__name__).splitlines()[0]
        if "weights only load failed" in str(error).lower():  # torch's advice would be to unpickle it anyway
            first = "its tensors hold pickled Python objects, which are not loaded"
        raise TrainingError(f"--resume: the checkpoint in {checkpoint.parent} cannot be loaded for this skill "
                            f"({first}); train without --resume to start afresh")


def _resumed_replay(model, fresh, replay_file: Path, note: Optional[Callable[[str], None]]) -> None:
    """The replay buffer saved with the checkpoint, so a resumed run goes on learning from what it had
    collected; without one that fits (a checkpoint of an older version, another `--envs`, a damaged file)
    the buffer is refilled for `learning_starts` steps before the next update, as at the start."""
    reason = "the checkpoint has no replay buffer beside it"
    if replay_file.is_file():
        try:
            replay.load(replay_file, model.replay_buffer)
            return
        except replay.ReplayMismatch as error:
            reason = str(error)
    model.replay_buffer.reset()
    model.learning_starts = model.num_timesteps + fresh.learning_starts
    if note is not None:
        note(f"--resume: {reason}; the replay buffer is refilled for {fresh.learning_starts} steps before the "
             "next update")


def _write_curve(folder: Path, curve: list[dict], title: str) -> None:
    with files.open_replacing(folder / "learning_curve.csv", "w", newline="") as handle:
        spread = ["spread"] if curve and "spread" in curve[0] else []  # a curriculum's spread (SI)
        writer = csv.DictWriter(handle, fieldnames=["episode", "reward", "length", "success", *spread])
        writer.writeheader()
        writer.writerows(curve)
    if not curve:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    episodes = np.array([r["episode"] for r in curve])
    success = np.array([r["success"] for r in curve], dtype=float)
    rate = np.array([success[max(0, i - 19):i + 1].mean() for i in range(len(success))])  # a point per episode
    fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
    ax.plot(episodes, rate * 100, marker="o" if len(curve) < 50 else None, ms=3,
            label="success of the last 20 episodes (of all, before 20)")
    ax.set_xlabel("training episode")
    ax.set_ylabel("success (%)")
    ax.set_ylim(-2, 102)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left")
    if "spread" in curve[0]:
        twin = ax.twinx()
        twin.step(episodes, [r["spread"] for r in curve], where="post", color="tab:orange", label="curriculum spread")
        twin.set_ylabel("curriculum spread (SI)")
        twin.legend(loc="lower right")
    fig.tight_layout()
    with files.open_replacing(folder / "learning_curve.png", "wb") as handle:
        fig.savefig(handle, format="png")
    plt.close(fig)
