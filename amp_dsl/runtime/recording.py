"""`run --record`: a GIF or MP4 of one episode, rendered by PyBullet's software renderer."""

from __future__ import annotations

from pathlib import Path

from amp_dsl import files
from amp_dsl.lang import model as m
from amp_dsl.runtime.episode import Episode
from amp_dsl.runtime.policy import choose_policies
from amp_dsl.runtime.program import CONTROL_RATE_HZ, compile_skill
from amp_dsl.runtime.session import open_world

FRAMES_PER_S = 25
SIZE = (640, 480)
CLOSE_UP_M = 0.22  #: camera distance: the held part and what it meets fill the middle of the frame


class RecordingError(Exception):
    """The video cannot be written (exit 2)."""


def close_up(world):
    """The frame `run --record` films (and an environment's `render`): the camera CLOSE_UP_M from the TCP,
    following it, SIZE pixels."""
    return world.physics.camera_image(world.robot.tcp_p, distance=CLOSE_UP_M, size=SIZE)


def record_episode(skill: m.Skill, seed: int, policy: str, path: Path) -> int:
    """Run one episode (seed `seed`) and write every 40th tick as a frame, the camera close on the TCP and
    each frame captioned with the time, the state and the wrist force; returns the frame count."""
    import imageio.v2 as imageio

    world = open_world(skill, seed=seed)
    frames = []
    every = int(round(CONTROL_RATE_HZ / FRAMES_PER_S))
    try:
        def capture(episode: Episode) -> None:
            if episode.net_tick % every == 0:
                frames.append(_captioned(close_up(world), f"{skill.name}, seed {seed}", episode))

        Episode(compile_skill(skill), world, choose_policies(skill, policy), observer=capture).run(seed)
    finally:
        world.close()
    if not frames:  # a frame every 40 ms: an episode that ended sooner gives none
        raise RecordingError(f"--record {path}: the episode ended before its first frame (one every "
                             f"{1000 // FRAMES_PER_S} ms); nothing was written")
    try:
        if path.suffix.lower() == ".gif":  # encoded in memory, so that only our own write can fail
            # imageio's pillow writer takes each frame's duration in milliseconds
            data = imageio.mimwrite("<bytes>", frames, format="GIF", duration=1000.0 / FRAMES_PER_S, loop=0)
            with files.open_replacing(path, "wb") as handle:
                handle.write(data)
        else:
            with files.replacing(path, suffix=path.suffix) as temporary:  # imageio picks the codec by the suffix
                _write_video(imageio, temporary, frames, path)
    except files.WriteError as error:
        raise RecordingError(f"--record {error}")
    except (ValueError, ImportError) as error:  # imageio's own messages run over several lines: the first
        first = (str(error).strip() or type(error).__name__).splitlines()[0]
        raise RecordingError(f"--record {path}: cannot write the video ({first}); a .gif needs no extra package")
    return len(frames)


def _captioned(image, title: str, episode: Episode):
    """The frame with a caption band: the run, net time, the active state, the wrist force in its task frame."""
    import numpy as np
    from PIL import Image, ImageDraw, ImageFont

    active = episode.active
    fx, fy, fz = (float(v) for v in active.signals.task_force[:3])
    lines = (f"{title}   t = {episode.net_tick / CONTROL_RATE_HZ:5.2f} s   state: {active.name}",
             f"wrist force  x {fx:+6.1f} N   y {fy:+6.1f} N   z {fz:+6.1f} N   |f| {np.hypot(np.hypot(fx, fy), fz):5.1f} N")
    picture = Image.fromarray(image)
    draw = ImageDraw.Draw(picture)
    font = ImageFont.load_default(size=15)
    draw.rectangle((0, 0, picture.width, 44), fill=(255, 255, 255))
    for k, line in enumerate(lines):
        draw.text((8, 4 + 19 * k), line, fill=(20, 20, 20), font=font)
    return np.asarray(picture)


def _write_video(imageio, temporary: Path, frames: list, path: Path) -> None:
    """Encode the frames into `temporary` with ffmpeg, then read the video back: an ffmpeg that a full disk
    or a file-size limit stopped may leave a cut-off file without a word, which would replace a good one.
    ffmpeg's own log stays quiet (it writes to the terminal, not into imageio's error)."""
    likely = "a full disk, a file-size limit or a folder it may not write?"
    try:
        # blocks of 8 pixels: the frames (640 x 480) need no resizing for the codec
        imageio.mimsave(temporary, frames, fps=FRAMES_PER_S, macro_block_size=8, ffmpeg_log_level="quiet")
    except OSError:  # ffmpeg ended early
        raise RecordingError(f"--record {path}: cannot write the video (the encoder stopped: {likely}); the file "
                             "there is as it was") from None
    if files.is_stream(temporary):  # a pipe or a device: written in place, nothing to read back or keep
        return
    try:
        with imageio.get_reader(temporary) as reader:
            readable = reader.count_frames()
    except (OSError, RuntimeError, ValueError, IndexError):
        readable = 0
    if readable != len(frames):
        raise RecordingError(f"--record {path}: the video came out cut short ({readable} of {len(frames)} frames "
                             f"readable: {likely}); the file there is as it was")
