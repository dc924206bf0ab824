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


def load(path: Path, buffer) -> int:
    """Fill `buffer` from `path`; the number of transitions it then holds. Raises `ReplayMismatch`."""
    with np.load(path, allow_pickle=False) as saved:
        missing = [name for name in _arrays(buffer) if name not in saved.files]
        if missing or "pos" not in saved.files or "full" not in saved.files:
            raise ReplayMismatch(f"replay.npz lacks {', '.join(missing) or 'its position'}")
        full, pos = bool(saved["full"]), int(saved["pos"])
        rows = buffer.buffer_size if full else pos
        if not 0 <= pos <= buffer.buffer_size or (full and pos == buffer.buffer_size):
            raise ReplayMismatch(f"replay.npz's position {pos} does not fit a buffer of {buffer.buffer_size}")
        for name, array in _arrays(buffer).items():
            stored = saved[name]
            if stored.shape != (rows, *array.shape[1:]) or stored.dtype != array.dtype:
                raise ReplayMismatch(f"replay.npz's {name} is {stored.dtype}{list(stored.shape)}, this training "
                                     f"keeps {array.dtype}{[rows, *array.shape[1:]]}")
            array[:rows] = stored
    buffer.pos, buffer.full = pos, full
    return buffer.size() * buffer.n_envs
