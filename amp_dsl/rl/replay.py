"""An off-policy learner's replay buffer kept beside its checkpoint, as plain arrays (no pickle).

SB3's checkpoint holds no replay buffer, and its own `save_replay_buffer`
pickles the buffer object. Without it a resumed SAC/TD3/DDPG run starts from
nothing: its first updates sample from a few transitions, or it has to wait
`learning_starts` steps again and lose what it had learned from. Here only the
filled rows of the buffer's arrays are written (`numpy.savez`) and read back
with `allow_pickle=False` into the buffer a fresh training builds, after their
shapes and types are checked against it.
"""

from __future__ import annotations

from pathlib import Path
from typing import BinaryIO

import numpy as np

ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


class ReplayMismatch(ValueError):
    """The saved buffer does not fit the buffer this training builds."""


def _arrays(buffer) -> dict[str, np.ndarray]:
    return {name: getattr(buffer, name) for name in ARRAYS if getattr(buffer, name, None) is not None}


def save(handle: BinaryIO, buffer) -> None:
    """The buffer's filled rows and its write position."""
    rows = buffer.buffer_size if buffer.full else buffer.pos
    np.savez(handle, pos=np.int64(buffer.pos), full=np.bool_(buffer.full),
             **{name: array[:rows] for name, array in _arrays(buffer).items()})


def load(path: Path, buffer) -> None:
    """Fill `buffer` from `path`; `ReplayMismatch` if the file cannot be read or does not fit."""
    try:
        with np.load(path, allow_pickle=False) as saved:
            _fill(buffer, saved)
    except ReplayMismatch:
        raise
    except Exception as error:  # numpy and zipfile raise many kinds for a damaged file (or pickled arrays)
        first = (str(error).strip() or type(error).__name__).splitlines()[0]
        raise ReplayMismatch(f"replay.npz cannot be read ({first})") from None


def _fill(buffer, saved) -> None:
    missing = [name for name in (*_arrays(buffer), "pos", "full") if name not in saved.files]
    if missing:
        raise ReplayMismatch(f"replay.npz lacks {', '.join(missing)}")
    if saved["full"].shape != () or saved["pos"].shape != ():
        raise ReplayMismatch("replay.npz's position is not one number")
    full, pos = bool(saved["full"]), int(saved["pos"])
    if not 0 <= pos < buffer.buffer_size:
        raise ReplayMismatch(f"replay.npz's position {pos} does not fit a buffer of {buffer.buffer_size}")
    rows = buffer.buffer_size if full else pos
    for name, array in _arrays(buffer).items():
        stored = saved[name]
        if stored.shape != (rows, *array.shape[1:]) or stored.dtype != array.dtype:
            raise ReplayMismatch(f"replay.npz's {name} is {stored.dtype}{list(stored.shape)}, this training "
                                 f"keeps {array.dtype}{[rows, *array.shape[1:]]}")
        array[:rows] = stored
    buffer.pos, buffer.full = pos, full
