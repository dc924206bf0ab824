"""A benchmark's independent jobs (a row's seed, a sweep of one row) here one after another, or as Ray tasks.

`--backend ray` runs each job as a Ray task that reserves `cpus` CPUs (a
training's environments), on a local Ray or the cluster at `--address`,
the way `amp-run sweep` does (`amp_dsl.rl.on_ray.connected`); the results
come back in the jobs' order, so that the tables are the sequential ones.
"""

from __future__ import annotations

from typing import Callable, Optional, Sequence


def add_arguments(parser) -> None:
    parser.add_argument("--backend", choices=("sequential", "ray"), default="sequential",
                        help="run the jobs here one after another (default) or as Ray tasks, in parallel")
    parser.add_argument("--address", default=None,
                        help="with --backend ray: HOST:PORT of a running Ray cluster (default: a local Ray)")


def run_jobs(function: Callable, jobs: Sequence[tuple], backend: str, address: Optional[str] = None,
             cpus: int = 1) -> list:
    """`function(*job)` for every job, in the jobs' order; an interrupted training (`finished`) stops the
    benchmark with its one line, from a Ray task too."""
    try:
        if backend == "sequential":
            return [function(*job) for job in jobs]
        import ray

        from amp_dsl.rl.on_ray import connected

        with connected(address):
            task = ray.remote(num_cpus=cpus, max_retries=0)(function)
            return ray.get([task.remote(*job) for job in jobs])
    except Interrupted as error:  # Ray's task error is an instance of its cause's class, the cause kept
        raise SystemExit(getattr(error, "cause", error).args[0]) from None


class Interrupted(Exception):
    """A job's training was interrupted (a SystemExit raised in a Ray task kills its worker silently)."""


def finished(result):
    """A training's result, or a stop of the whole benchmark if the training was interrupted (Ctrl-C,
    SIGTERM): its policy is partial, or none was written, and no row should stand on it."""
    if result.interrupted:
        raise Interrupted(f"interrupted: `{result.primitive}` stopped after {result.episodes} training "
                         f"episode{'s' * (result.episodes != 1)}; no results were written")
    return result
