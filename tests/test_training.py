"""Training adaptive primitives: policy files, fingerprints, safe loading, resume."""

from __future__ import annotations

import json
import pickle
import tempfile
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT

from amp_dsl.cli import run
from amp_dsl.runtime import policy_file
from amp_dsl.rl.train import TrainingError, train

HAN = ROOT / "skills" / "han_modular.mpnet"


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("policy")
    result = train(HAN, "insert", episodes=4, out=out, seed=1)
    return result, Path(result.policy)


def test_train_writes_a_policy_with_its_fingerprint(trained):
    result, path = trained
    assert result.episodes == 4 and result.env_steps > 0 and not result.interrupted
    tensors, header = policy_file.load(path)
    assert header["fingerprint"]["observe"] == ["force.x", "force.y", "force.z", "pose.z", "action.x", "action.y"]
    assert header["fingerprint"]["learned_axes"][0] == {"axis": "x", "kind": "velocity", "low": -0.01,
                                                        "high": 0.01, "residual": False}
    assert header["fingerprint"]["algorithm"] == "ppo" and header["fingerprint"]["net"] == [256, 256]
    assert any(name.startswith("mlp_extractor.policy_net") for name in tensors)
    # the project's defaults: normalised observations (statistics in the file), exploration at 0.14 of
    # the range (4 episodes are fewer than one 150-step rollout, so no update has moved it yet)
    assert header["fingerprint"]["normalize"] is True and tensors["normalize.mean"].shape == (6,)
    assert np.allclose(tensors["log_std"], -2.0)
    curve = (path.parent / "han_modular_insert.insert.training" / "learning_curve.csv").read_text().splitlines()
    assert curve[0] == "episode,reward,length,success" and len(curve) == 5


def test_run_and_eval_use_the_trained_policy(trained, capsys):
    _, path = trained
    assert run(["run", str(HAN), "--policy", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"][0]["path"][:2] == ["approach", "insert"]
    assert run(["eval", str(HAN), "--policy", str(path), "--episodes", "2", "--json"]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert set(stats["force_peak_n"]) == {"x", "y", "z"} and 0.0 <= stats["success_rate"] <= 1.0
    assert not any("duration" in key for key in stats if key not in ("mean_duration_s", "duration_std_s"))


def test_a_policy_for_another_range_is_refused(trained, tmp_path, capsys):
    _, path = trained
    other = tmp_path / "han_wide.mpnet"
    other.write_text(HAN.read_text().replace("velocity in [-10, 10] mm/s", "velocity in [-20, 20] mm/s")
                     .replace("velocity 50 mm/s", "velocity 80 mm/s"))
    assert run(["run", str(other), "--policy", str(path)]) == 2
    err = capsys.readouterr().err
    assert "trained for a different `insert` (learned axis x: trained for velocity in [-0.01, 0.01] m/s, the " \
        "skill has velocity in [-0.02, 0.02] m/s" in err and "retrain" in err


def test_a_policy_for_other_observations_is_refused(trained, tmp_path, capsys):
    _, path = trained
    other = tmp_path / "han_changed.mpnet"
    other.write_text(HAN.read_text().replace("observe force.x, force.y, force.z, pose.z, action.x, action.y",
                                             "observe force.x, force.y, force.z, pose.z"))
    assert run(["eval", str(other), "--policy", str(path), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert "trained for a different `insert` (observe" in err and "retrain" in err and len(err.splitlines()) == 1


def test_a_policy_trained_with_another_algorithm_is_accepted(trained, tmp_path, capsys):
    """As after `amp-run train --algo ppo` for a skill whose learn block says recurrent_ppo."""
    _, path = trained
    other = tmp_path / "han_recurrent.mpnet"
    other.write_text(HAN.read_text().replace("algorithm ppo", "algorithm recurrent_ppo"))
    assert run(["eval", str(other), "--policy", str(path), "--episodes", "1", "--json"]) == 0
    captured = capsys.readouterr()
    assert 0.0 <= json.loads(captured.out)["success_rate"] <= 1.0
    assert "`insert` runs a policy trained with ppo (its learn block says recurrent_ppo)" in captured.err


def test_a_policy_file_cannot_execute_code_when_loaded(tmp_path, capsys):
    marker = tmp_path / "pwned"

    class Payload:
        def __reduce__(self):
            return (Path.touch, (marker,))

    evil = tmp_path / "evil.safetensors"
    evil.write_bytes(pickle.dumps(Payload()))
    assert run(["run", str(HAN), "--policy", str(evil)]) == 2
    assert "not a policy file" in capsys.readouterr().err
    assert not marker.exists()


def test_interrupted_training_resumes_to_the_same_budget(tmp_path, monkeypatch):
    from amp_dsl.rl.env import AdaptivePrimitiveEnv

    calls, seeds, reset = [], [], AdaptivePrimitiveEnv.reset

    def recording(self, **kwargs):
        out = reset(self, **kwargs)
        seeds.append(self.episode.seed)
        return out

    monkeypatch.setattr(AdaptivePrimitiveEnv, "reset", recording)

    def interrupt_after_two(done, total, success, reward):
        calls.append(done)
        if done == 2 and len(calls) == 2:
            raise KeyboardInterrupt

    first = train(HAN, "insert", episodes=5, out=tmp_path, seed=2, progress=interrupt_after_two)
    assert first.interrupted and first.episodes == 2
    second = train(HAN, "insert", episodes=5, out=tmp_path, seed=2, resume=True)
    assert not second.interrupted and second.episodes == 5
    assert [row["episode"] for row in second.curve] == [1, 2, 3, 4, 5]
    first_run, resumed = seeds[:2], seeds[3:6]  # the first run also reset once more before it stopped
    assert not set(first_run) & set(resumed)  # the resumed run goes on to new episodes, it does not replay


def test_a_fresh_run_keeps_the_previous_policy(tmp_path, capsys):
    argv = ["train", str(HAN), "--episodes", "2", "--out", str(tmp_path), "--json"]
    assert run(argv) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["previous"] is None
    policy = Path(first["policy"])
    old = policy.read_bytes()
    assert run(argv[:-1] + ["--seed", "5"]) == 0
    kept = policy.with_name("han_modular_insert.insert.prev.safetensors")
    assert f"(the previous one kept as {kept})" in capsys.readouterr().err
    assert kept.read_bytes() == old and policy.read_bytes() != old
    assert run(argv) == 0
    assert json.loads(capsys.readouterr().out)["previous"] == str(kept)
    assert policy_file.load(kept)[1]["seed"] == 5  # an older .prev is replaced


def test_training_leaves_no_log_folder_in_the_temporary_folder(tmp_path, monkeypatch):
    """Given no logger, SB3 makes an empty log folder (`SB3-<date and time>`) in the temporary folder at every
    `learn`: a user who trains often, or a sweep, collects hundreds of them."""
    temporary = tmp_path / "temporary"
    temporary.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temporary))
    train(HAN, "insert", episodes=2, out=tmp_path / "out", seed=0)
    assert not list(temporary.glob("SB3-*"))  # (caches kept there, lark's and torch's, are reused, not added)


WORK = "han_modular_insert.insert.training"


def test_an_interrupted_run_never_replaces_the_last_finished_policy(tmp_path):
    """One interrupted before its first update writes no policy; one interrupted after it writes its policy,
    but a later fresh run does not keep that one as `.prev` in place of the last finished policy."""
    notes = []
    policy = Path(train(HAN, "insert", episodes=2, out=tmp_path, seed=3).policy)
    trained = policy.read_bytes()

    def interrupt_after_one(done, total, success, reward):
        raise KeyboardInterrupt

    for _ in range(2):  # PPO's first update needs n_steps = 150 steps: five episodes
        early = train(HAN, "insert", episodes=8, out=tmp_path, seed=4, progress=interrupt_after_one, note=notes.append)
        assert early.interrupted and early.policy is None and early.as_json()["policy"] is None
        assert policy.read_bytes() == trained
    assert len(notes) == 3 and notes[0] == notes[2]
    assert notes[0].startswith("interrupted before ppo updated its policy: no policy was written")
    assert notes[1].startswith(f"this fresh run replaces the checkpoint in {tmp_path / WORK} of an interrupted run "
                               "(1 of 8 episodes)")
    resumed = train(HAN, "insert", episodes=8, out=tmp_path, seed=4, resume=True)  # the checkpoint resumes
    kept = policy.with_name("han_modular_insert.insert.prev.safetensors")
    assert resumed.episodes == 8 and resumed.previous == str(kept)  # the finished policy it replaced is kept
    assert kept.read_bytes() == trained

    kept.unlink(missing_ok=True)
    assert train(HAN, "insert", episodes=2, out=tmp_path, seed=5).previous == str(kept)
    finished_bytes = policy.read_bytes()

    def interrupt_after_six(done, total, success, reward):
        if done == 6:
            raise KeyboardInterrupt

    for seed in (6, 7):  # each learns (one update after five episodes) and writes its policy so far
        partial = train(HAN, "insert", episodes=10, out=tmp_path, seed=seed, progress=interrupt_after_six)
        assert partial.interrupted and partial.policy == str(policy)
        assert policy_file.load(policy)[1]["interrupted"] is True
    assert kept.read_bytes() == finished_bytes  # the last finished policy, not the first interrupted one


def test_a_checkpoint_with_statistics_that_do_not_fit_is_refused_in_one_line(tmp_path):
    """Statistics of another size loaded and failed at the first update, in torch's words and a traceback."""
    def interrupt(done, total, success, reward):
        raise KeyboardInterrupt

    train(HAN, "insert", episodes=8, out=tmp_path, seed=4, progress=interrupt)
    statistics = tmp_path / WORK / "normalize.npz"
    for name in ("obs", "ret"):
        assert np.load(statistics)[f"{name}_mean"].size
    for mean, var, says in ((np.zeros(3), np.ones(3), "its obs statistics have 3 entries, this skill's 6"),
                            (np.zeros(6), -np.ones(6), "its obs statistics are not finite, or not a variance")):
        np.savez(statistics, obs_mean=mean, obs_var=var, obs_count=np.ones(()), ret_mean=np.zeros(()),
                 ret_var=np.ones(()), ret_count=np.ones(()))
        with pytest.raises(TrainingError, match=f"cannot be loaded for this skill \\({says}\\)"):
            train(HAN, "insert", episodes=10, out=tmp_path, seed=4, resume=True)


def test_sb3s_remarks_on_the_settings_are_notes_not_python_warnings(tmp_path, recwarn):
    """PPO warns when its rollout is not a whole number of mini-batches: one `note:` line, no warning text."""
    skill = tmp_path / "batch.mpnet"
    skill.write_text(HAN.read_text().replace("batch_size = 150", "batch_size = 64"))
    notes = []
    train(skill, "insert", episodes=1, out=tmp_path, note=notes.append)
    (remark,) = [n for n in notes if n.startswith("PPO: ")]
    assert "mini-batch size of 64" in remark and "\n" not in remark
    assert not [w for w in recwarn if "mini-batch" in str(w.message)]


@pytest.fixture
def buffered(monkeypatch) -> list[int]:
    """The replay buffer's size at every SAC update, as a list filled while the test trains."""
    from stable_baselines3 import SAC

    sizes, real = [], SAC.train

    def recording(self, *args, **kwargs):
        sizes.append(self.replay_buffer.size())
        return real(self, *args, **kwargs)

    monkeypatch.setattr(SAC, "train", recording)
    return sizes


def test_a_resumed_off_policy_run_goes_on_with_its_replay_buffer(tmp_path, buffered):
    """SB3's checkpoint holds no replay buffer; the one kept beside it (`replay.npz`, no pickle) gives the
    resumed run every transition collected before, so its first update samples from all of them."""
    skill = ROOT / "examples" / "learned_search.mpnet"
    first = train(skill, "search", episodes=4, out=tmp_path)
    assert buffered and min(buffered) > 100  # SAC's learning_starts
    buffered.clear()
    notes = []
    resumed = train(skill, "search", episodes=9, out=tmp_path, resume=True, note=notes.append)
    assert resumed.episodes == 9 and not [n for n in notes if "replay" in n]
    # every step of both runs but the one each stop drops (SB3 stores a step after the callback that
    # can stop it): the first update after the resume samples from the first run's steps and its own
    assert buffered[0] == first.env_steps
    assert buffered[-1] == resumed.env_steps - 2


def test_a_resume_without_a_fitting_replay_buffer_refills_it_before_it_updates(tmp_path, buffered):
    """A checkpoint with no replay buffer beside it (or one saved for another `--envs`) is resumed with an
    empty buffer, refilled for `learning_starts` steps before the next update, as a fresh run's; a note
    says why."""
    skill = ROOT / "examples" / "learned_search.mpnet"
    train(skill, "search", episodes=4, out=tmp_path)
    (replay_file,) = tmp_path.glob("*.training/replay.npz")
    replay_file.unlink()
    buffered.clear()
    notes = []
    assert train(skill, "search", episodes=9, out=tmp_path, resume=True, note=notes.append).episodes == 9
    assert buffered and min(buffered) > 100
    assert [n for n in notes if "no replay buffer" in n and "refilled for 100 steps" in n]
    train(skill, "search", episodes=12, out=tmp_path, resume=True, envs=2, note=notes.append)
    assert [n for n in notes if "observations is float32[" in n and "refilled" in n]
    replay_file.write_bytes(b"not a zip")  # damaged: refilled too, with one line
    train(skill, "search", episodes=14, out=tmp_path, resume=True, note=notes.append)
    assert [n for n in notes if "replay.npz cannot be read" in n and "refilled" in n]


def test_a_short_resume_of_an_off_policy_run_that_updates_gets_no_false_note(tmp_path):
    """`learning_starts` counts the whole training's steps: a run that updates already goes on updating
    after a resume of 40 steps, while one whose buffer must be refilled waits the user's 100 again."""
    skill = ROOT / "examples" / "learned_search.mpnet"
    train(skill, "search", episodes=3, out=tmp_path)  # 120 steps: updates from step 101
    notes = []
    train(skill, "search", episodes=4, out=tmp_path, resume=True, note=notes.append)
    assert not [n for n in notes if "will not learn" in n]
    (replay_file,) = tmp_path.glob("*.training/replay.npz")
    replay_file.unlink()
    train(skill, "search", episodes=5, out=tmp_path, resume=True, note=notes.append)
    (late,) = [n for n in notes if "will not learn" in n]
    assert "learning_starts = 100 steps (its replay buffer is refilled)" in late


@pytest.mark.parametrize("damage", ["version", "position"])
def test_a_replay_buffer_damaged_in_any_way_is_refilled_with_one_note(tmp_path, damage):
    skill = ROOT / "examples" / "learned_search.mpnet"
    train(skill, "search", episodes=3, out=tmp_path)
    (replay_file,) = tmp_path.glob("*.training/replay.npz")
    if damage == "version":  # the "version needed" of the first entry: zipfile raises NotImplementedError
        data = bytearray(replay_file.read_bytes())
        data[data.find(b"PK\x01\x02") + 6] = 109
        replay_file.write_bytes(bytes(data))
    else:  # a position that is not one number
        with np.load(replay_file) as saved:
            arrays = {name: saved[name] for name in saved.files}
        np.savez(replay_file, **(arrays | {"pos": np.array([1, 2, 3])}))
    notes = []
    assert train(skill, "search", episodes=4, out=tmp_path, resume=True, note=notes.append).episodes == 4
    assert [n for n in notes if "replay.npz" in n and "refilled" in n]


def test_a_folder_where_training_keeps_a_file_is_refused_before_training(tmp_path):
    skill = ROOT / "examples" / "learned_search.mpnet"
    train(skill, "search", episodes=1, out=tmp_path)
    (work,) = tmp_path.glob("*.training")
    (work / "replay.npz").unlink()
    (work / "replay.npz").mkdir()
    state = (work / "state.json").read_text()
    with pytest.raises(TrainingError, match="replay.npz: is a folder where training keeps a file"):
        train(skill, "search", episodes=3, out=tmp_path, resume=True)
    assert (work / "state.json").read_text() == state


def test_a_learning_curve_that_cannot_be_written_says_the_policy_was(tmp_path):
    from amp_dsl import files

    work = tmp_path / WORK
    work.mkdir()
    (work / "learning_curve.png").symlink_to("/dev/full")
    with pytest.raises(files.WriteError, match=r"learning_curve\.png.*No space left on device; the policy was "
                                                r"written to .*han_modular_insert\.insert\.safetensors"):
        train(HAN, "insert", episodes=6, out=tmp_path, seed=3)
    assert policy_file.is_policy_file(tmp_path / "han_modular_insert.insert.safetensors")


def test_a_folder_where_the_replaced_policy_is_kept_is_refused_before_training(tmp_path):
    train(HAN, "insert", episodes=1, out=tmp_path, seed=3)
    (tmp_path / "han_modular_insert.insert.prev.safetensors").mkdir()
    trained = []
    with pytest.raises(TrainingError, match=r"insert\.prev\.safetensors: the policy this replaces is kept there, "
                                            "but it is a folder; move it away"):
        train(HAN, "insert", episodes=2, out=tmp_path, progress=lambda *seen: trained.append(seen))
    assert trained == []


def test_resume_continues_the_interrupted_runs_budget_and_algorithm(tmp_path):
    def interrupt_after_one(done, total, success, reward):
        if done == 1:
            raise KeyboardInterrupt

    first = train(HAN, "insert", algorithm="recurrent_ppo", episodes=3, out=tmp_path, progress=interrupt_after_one)
    assert first.interrupted and first.episodes == 1 and first.as_json()["interrupted"] is True
    state = json.loads((tmp_path / "han_modular_insert.insert.training" / "state.json").read_text())
    assert state["budget"] == 3 and state["algorithm"] == "recurrent_ppo"
    second = train(HAN, "insert", out=tmp_path, resume=True)  # neither --episodes nor --algo
    assert not second.interrupted and second.episodes == 3 and second.previous is None
    assert "interrupted" not in second.as_json()
    assert policy_file.load(Path(second.policy))[1]["fingerprint"]["algorithm"] == "recurrent_ppo"


@pytest.mark.parametrize("old, new, message", [
    ("velocity in [-10, 10] mm/s", "velocity in [-8, 8] mm/s",
     r"\(learned axis x: trained for velocity in \[-0.01, 0.01\] m/s, the skill has velocity in \[-0.008, 0.008\] m/s; "
     r"learned axis y"),
    ("net = [256, 256]", "net = [32]", r"\(net: trained for \[256, 256\], the skill has \[32\]"),
    ("net = [256, 256]", "net = [256, 256], normalize = false", r"\(normalize: trained for true, the skill has false"),
    ("net = [256, 256]", "net = [256, 256], use_sde = true", r"trained with use_sde = false"),
])
def test_resume_refuses_a_checkpoint_of_another_interface_network_or_normalisation(tmp_path, old, new, message):
    from amp_dsl.rl.train import TrainingError

    skill = tmp_path / "han.mpnet"
    skill.write_text(HAN.read_text())

    def interrupt_after_one(done, total, success, reward):
        if done == 1:
            raise KeyboardInterrupt

    assert train(skill, "insert", episodes=3, out=tmp_path / "o", progress=interrupt_after_one).interrupted
    assert HAN.read_text().count(old) == 1
    skill.write_text(HAN.read_text().replace(old, new))
    with pytest.raises(TrainingError, match=r"--resume: the checkpoint in .* " + message):
        train(skill, "insert", out=tmp_path / "o", resume=True)


def test_resume_with_the_budget_spent_says_so(tmp_path):
    import pytest

    from amp_dsl.rl.train import TrainingError

    assert not train(HAN, "insert", episodes=2, out=tmp_path).interrupted
    with pytest.raises(TrainingError, match=r"--resume --episodes 1: the checkpoint in .* has trained 2 episodes of "
                                            r"a budget of 1; give --episodes above 2"):
        train(HAN, "insert", episodes=1, out=tmp_path, resume=True)
    with pytest.raises(TrainingError, match=r"--resume: the checkpoint .* has trained 2 episodes of a budget of 2"):
        train(HAN, "insert", out=tmp_path, resume=True)


class _Planted:
    """A pickle that leaves a file behind when it is unpickled."""

    def __init__(self, path: Path):
        self.path = path

    def __reduce__(self):
        return (Path.touch, (self.path,))


def _plant(checkpoint: Path, key: str, path: Path) -> None:
    import base64
    import zipfile

    with zipfile.ZipFile(checkpoint) as archive:
        entries = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(entries["data"])
    data[key] = {":type:": "planted", ":serialized:": base64.b64encode(pickle.dumps(_Planted(path))).decode()}
    entries["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(checkpoint, "w") as archive:
        for name, content in entries.items():
            archive.writestr(name, content)


def test_resuming_unpickles_nothing_from_the_checkpoint(tmp_path):
    def interrupt_after_one(done, total, success, reward):
        if done == 1:
            raise KeyboardInterrupt

    assert train(HAN, "insert", episodes=3, out=tmp_path, progress=interrupt_after_one).interrupted
    checkpoint = tmp_path / "han_modular_insert.insert.training" / "checkpoint.zip"
    planted = tmp_path / "planted"
    _plant(checkpoint, "observation_space", planted)  # a key SB3 writes: taken from the skill instead
    resumed = train(HAN, "insert", out=tmp_path, resume=True)
    assert resumed.episodes == 3 and not resumed.interrupted and not planted.exists()
    _plant(checkpoint, "a_callable_of_its_own", planted)  # a key no training writes: refused
    with pytest.raises(TrainingError, match="Python objects a training does not write: a_callable_of_its_own"):
        train(HAN, "insert", episodes=4, out=tmp_path, resume=True)
    assert not planted.exists()
    import io
    import zipfile

    import torch

    with zipfile.ZipFile(checkpoint) as archive:
        entries = {name: archive.read(name) for name in archive.namelist()}
    pickled = io.BytesIO()
    torch.save({"state": _Planted(planted)}, pickled)  # tensors' file with a pickled object in it
    entries["policy.optimizer.pth"] = pickled.getvalue()
    entries["data"] = json.dumps({k: v for k, v in json.loads(entries["data"]).items()
                                  if k != "a_callable_of_its_own"}).encode()
    with zipfile.ZipFile(checkpoint, "w") as archive:
        for name, content in entries.items():
            archive.writestr(name, content)
    with pytest.raises(TrainingError, match=r"\(its tensors hold pickled Python objects, which are not loaded\)"):
        train(HAN, "insert", episodes=4, out=tmp_path, resume=True)
    assert not planted.exists()


def test_a_failed_checkpoint_write_keeps_the_previous_checkpoint(tmp_path, monkeypatch, capsys):
    from stable_baselines3 import PPO
    from stable_baselines3.common.base_class import BaseAlgorithm

    real, saves = BaseAlgorithm.save, []

    def full_disk_at_the_third(self, path, *args, **kwargs):
        saves.append(path)
        if len(saves) == 3:
            Path(path).write_bytes(b"PK\x03\x04 half")
            raise OSError(28, "No space left on device")
        return real(self, path, *args, **kwargs)

    monkeypatch.setattr(BaseAlgorithm, "save", full_disk_at_the_third)
    assert run(["train", str(HAN), "--episodes", "4", "--out", str(tmp_path)]) == 2
    err = [line for line in capsys.readouterr().err.strip().splitlines() if not line.startswith("amp-run: note:")]
    assert len(err) == 1 and err[0].endswith("checkpoint.zip: cannot write: No space left on device")
    work = tmp_path / "han_modular_insert.insert.training"
    assert sorted(p.name for p in work.iterdir()) == ["checkpoint.zip", "normalize.npz", "state.json"]
    assert json.loads((work / "state.json").read_text())["episodes"] == 2
    PPO.load(work / "checkpoint.zip", device="cpu")
    monkeypatch.undo()
    resumed = train(HAN, "insert", out=tmp_path, resume=True)
    assert resumed.episodes == 4 and [row["episode"] for row in resumed.curve] == [1, 2, 3, 4]


def test_signals_while_a_checkpoint_is_written_wait_for_it_then_stop_training(tmp_path, monkeypatch):
    """Ctrl-C and SIGTERM that arrive in the middle of writing the checkpoint: it is finished, training
    stops at the next step, and the final checkpoint is written whole (and no policy: none was learned yet)."""
    import os
    import signal

    from stable_baselines3 import PPO
    from stable_baselines3.common.base_class import BaseAlgorithm

    real = BaseAlgorithm.save

    def interrupted_save(self, path, *args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGTERM)
        return real(self, path, *args, **kwargs)

    monkeypatch.setattr(BaseAlgorithm, "save", interrupted_save)
    handlers = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    result = train(HAN, "insert", episodes=10, out=tmp_path)
    assert result.interrupted and result.episodes == 1  # the first checkpoint comes after one episode
    work = tmp_path / "han_modular_insert.insert.training"
    assert json.loads((work / "state.json").read_text())["episodes"] == 1
    PPO.load(work / "checkpoint.zip", device="cpu")
    assert result.policy is None and not list(tmp_path.glob("*.safetensors"))
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == handlers  # the caller's again


def test_a_step_budget_ends_training_before_the_episode_budget(tmp_path):
    result = train(HAN, "insert", episodes=1000, steps=45, out=tmp_path, seed=2)
    assert 45 <= result.env_steps < 45 + 30 and not result.interrupted   # within the episode under way
    assert result.episodes < 1000


def test_a_step_budget_checkpoints_at_every_tenth_of_its_steps(tmp_path, monkeypatch):
    from amp_dsl import files

    written = []
    together = files.writing_together
    monkeypatch.setattr(files, "writing_together", lambda: (written.append(1), together())[1])
    train(HAN, "insert", episodes=10**6, steps=90, out=tmp_path, seed=2)   # 30-step episodes, 9 steps a tenth
    assert len(written) >= 3 + 1   # every episode's end crosses a tenth, and the final save


def test_a_budget_too_small_for_one_update_is_said_before_training(tmp_path, capsys):
    """PPO updates after a rollout of n_steps; 4 episodes of the Han net cannot fill one."""
    assert run(["train", str(HAN), "--episodes", "4", "--out", str(tmp_path)]) == 0
    notes = [line for line in capsys.readouterr().err.splitlines() if line.startswith("amp-run: note:")]
    assert len(notes) == 1 and "will not learn" in notes[0] and "n_steps" in notes[0]


def test_a_run_that_never_updated_says_so(tmp_path, capsys):
    """Five episodes of the tutorial may reach PPO's first rollout of 200 steps, which no note says before
    training; the budget is spent on the rollout's last step, before the update."""
    skill = ROOT / "docs" / "tutorials" / "first_learned.mpnet"
    assert run(["train", str(skill), "--episodes", "5", "--out", str(tmp_path)]) == 0
    notes = [line for line in capsys.readouterr().err.splitlines() if line.startswith("amp-run: note:")]
    assert len(notes) == 1 and "never updated" in notes[0] and "untrained" in notes[0]


def test_a_resume_names_the_settings_the_checkpoint_keeps(tmp_path):
    """SB3 restores a resumed model's settings from its checkpoint, learning rate included: hyperparameters
    changed in the learn block since then do not apply, and one note names each with both values."""
    skill = tmp_path / "search.mpnet"
    text = (ROOT / "examples" / "learned_search.mpnet").read_text()
    assert text.count("            noise gaussian(0.2)\n") == 1
    skill.write_text(text.replace("            noise gaussian(0.2)\n", "            noise gaussian(0.2)\n"
                                  "            hyper {\n                buffer_size = 5000\n            }\n"))
    train(skill, "search", episodes=3, out=tmp_path)
    notes = []
    train(skill, "search", episodes=4, out=tmp_path, resume=True, note=notes.append)
    assert not [n for n in notes if "keeps" in n]
    skill.write_text(skill.read_text().replace("buffer_size = 5000", "buffer_size = 8000,\n                "
                                               "learning_rate = 1e-3"))
    train(skill, "search", episodes=5, out=tmp_path, resume=True, note=notes.append)
    (kept,) = [n for n in notes if "keeps" in n]
    assert "buffer_size = 5000 (the learn block: 8000)" in kept
    assert "learning_rate = 0.0003 (the learn block: 0.001)" in kept


def test_an_environment_process_that_dies_ends_the_training_in_one_line(tmp_path):
    """A killed worker of `--envs 2` reached the command line as a Ctrl-C (click's reading of an EOFError) or
    as a closed stdout (a BrokenPipeError), and wrote nothing; the last one forked (its pipe open in the
    first, which was forked before it) left the trainer waiting forever."""
    import multiprocessing
    import os
    import signal

    for last in (False, True):
        def kill_a_worker(done, total, success, reward):
            workers = sorted(multiprocessing.active_children(), key=lambda p: p.pid)
            if workers:
                os.kill(workers[-1 if last else 0].pid, signal.SIGKILL)

        with pytest.raises(TrainingError, match=r"--envs 2: an environment's process ended during training \("):
            train(HAN, "insert", episodes=20, envs=2, out=tmp_path / str(last), seed=8, progress=kill_a_worker)


@pytest.mark.parametrize("envs", [1, 2])
def test_a_value_that_is_not_finite_ends_the_training_in_one_line(tmp_path, capfd, envs):
    """The environment's own words, from this process or from an environment's: with `--envs 2` the worker
    printed a traceback and the trainer blamed a kill or a lack of memory."""
    text = (ROOT / "docs" / "tutorials" / "first_learned.mpnet").read_text()
    skill = tmp_path / "first_learned.mpnet"
    skill.write_text(text.replace("reward -0.1 * depth / 1 mm  #", "reward -0.1 * depth / 1 mm + 1 / (1 - steps)  #"))
    with pytest.raises(TrainingError) as stopped:
        train(skill, "search", episodes=3, envs=envs, out=tmp_path / "out")
    assert str(stopped.value) == ("search: `reward -0.1 * depth / 1 mm + 1 / (1 - steps)` is inf (line 46); change it "
                                  "so that it is finite wherever the primitive can be; training stopped")
    assert "Traceback" not in capfd.readouterr().err
