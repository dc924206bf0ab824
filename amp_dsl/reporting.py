"""Tables and summaries for people (rich), printed to stderr so that --json keeps stdout clean."""

from __future__ import annotations

from rich.console import Console
from rich.markup import escape
from rich.table import Table

console = Console(stderr=True, highlight=False)


def note(text: str) -> None:
    """One line for the user, never wrapped (it may be read by a program)."""
    say(f"note: {text}")


def say(text: str) -> None:
    """A line as written, never wrapped: paths and reasons may hold `[...]`, which is no markup here."""
    console.print(text, soft_wrap=True, markup=False)


class Bar:
    """A transient progress bar on stderr (label, bar, done/total, optional statistics, time), shown
    only on a terminal: elsewhere rich would leave a blank line where it was."""

    def __init__(self, label: str, total: int, quiet: bool = False, stats: bool = False):
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )

        columns = [TextColumn(label), BarColumn(), MofNCompleteColumn()]
        columns += [TextColumn("{task.fields[stats]}")] if stats else []
        self.progress = Progress(*columns, TimeElapsedColumn(), console=console, transient=True,
                                 disable=quiet or not console.is_terminal)
        self.task = self.progress.add_task(label, total=total, stats="")
        self.progress.start()

    def advance(self) -> None:
        self.progress.advance(self.task)

    def update(self, done: int, total: int, stats: str) -> None:
        self.progress.update(self.task, completed=done, total=total, stats=stats)

    def stop(self) -> None:
        self.progress.stop()


def run_table(summary) -> None:
    table = Table(title=f"{summary.skill} in {summary.world}", title_justify="left")
    for column, justify in (("episode", "right"), ("seed", "right"), ("outcome", "left"), ("duration", "right"),
                            ("peak force", "right"), ("path / reason", "left")):
        table.add_column(column, justify=justify)
    for n, e in enumerate(summary.episodes):
        style = "green" if e.outcome == "success" else "red"
        detail = escape(" > ".join(e.path) + (f"\n{e.reason}" if e.reason else ""))
        table.add_row(str(n), str(e.seed), f"[{style}]{e.outcome}[/]", f"{e.duration_s:.3f} s",
                      f"{e.peak_force_n:.1f} N", detail)
    console.print(table)
    successes = sum(e.outcome == "success" for e in summary.episodes)
    mean = summary.mean_duration_s
    line = ((f"success {successes}/{len(summary.episodes)} ({summary.success_rate:.0%})"
             + (f", mean duration {mean:.2f} s" if mean is not None else "")
             + f", {summary.ticks_per_s:,.0f} control ticks/s") if summary.episodes else "no episode finished")
    if summary.interrupted:
        line += " (interrupted: finished episodes only)"
    console.print(line, soft_wrap=True)


def demonstration_table(name: str, data: dict) -> None:
    """`demo show`: the demonstration's samples, duration and bottleneck, and its via-points (world mm)."""
    console.print(f"{escape(name)}: {data['samples']} samples over {data['duration_s']:.3f} s, bottleneck at "
                  f"t = {data['t_m']:.3f} of it ({data['t_m'] * data['duration_s']:.3f} s in)", soft_wrap=True)
    table = Table()
    for column in ("via-point", "t", "x (mm)", "y (mm)", "z (mm)"):
        table.add_column(column, justify="left" if column == "via-point" else "right")
    for label, point in zip(("start", "bottleneck", "goal"), data["via"]):
        table.add_row(label, f"{point['t']:.3f}", *(f"{point[k] * 1e3:.2f}" for k in "xyz"))
    console.print(table)


def verify_table(checks, reasons: dict[str, int]) -> None:
    """The verify block's bounds against the measured values, and the failure reasons counted."""
    table = Table(title="verify", title_justify="left")
    for column in ("bound", "required", "measured", "holds"):
        table.add_column(column)
    for c in checks:
        judged = "-" if c.holds is None else "[green]yes[/]" if c.holds else "[red]no[/]"
        table.add_row(c.bound, c.required, c.measured, judged)
    console.print(table)
    if reasons:
        failures = Table(title="failures", title_justify="left")
        failures.add_column("reason")
        failures.add_column("runs", justify="right")
        for reason, count in reasons.items():
            failures.add_row(escape(reason), str(count))
        console.print(failures)


def eval_table(stats: dict) -> None:
    table = Table(title="evaluation", title_justify="left")
    for column in ("success", "duration (s)", "force x mean / peak (N)", "force y mean / peak (N)",
                   "force z mean / peak (N)"):
        table.add_column(column, justify="right")
    duration = ("-" if stats["mean_duration_s"] is None
                else f"{stats['mean_duration_s']:.2f} +- {stats['duration_std_s']:.2f}")
    if stats["success_rate"] is None:  # interrupted before any episode ended
        table.add_row("-", "-", "-", "-", "-")
    else:
        forces = [f"{stats['force_mean_n'][a]:.2f} / {stats['force_peak_n'][a]:.1f}" for a in "xyz"]
        table.add_row(f"{stats['success_rate']:.0%}", duration, *forces)
    console.print(table)


class SweepBoard:
    """The live table of a sweep: one line per trial (its grid values, seed, state, progress, result)."""

    def __init__(self, trials, describe, earlier: set[str], quiet: bool = False):
        from rich.live import Live

        self.describe = describe
        self.rows = {t.name: {"trial": t, "state": "finished" if t.name in earlier else "pending", "episodes": "",
                              "success": "", "note": "(earlier run)" if t.name in earlier else ""} for t in trials}
        self.live = Live(self._table(), console=console, refresh_per_second=2, transient=True,
                         auto_refresh=False) if not quiet and console.is_terminal else None
        if self.live is not None:
            self.live.start()

    def event(self, trial, kind: str, data: dict) -> None:
        """A trial's event from the sweep's runner (`amp_dsl.rl.on_ray.run`)."""
        if kind == "started":
            self.update(trial, state="running")
        elif kind == "progress":
            rate = data.get("recent_success")
            self.update(trial, episodes=f"{data.get('episodes', 0)}/{data.get('budget', '?')}",
                        success="" if rate is None else f"{rate:.0%} (last 20)")
        elif kind == "finished":
            self.update(trial, state="finished", success=f"{data['success_rate']:.0%} (eval)", note="")
        else:
            self.update(trial, state="failed", note=data["error"])

    def update(self, trial, **values) -> None:
        self.rows[trial.name].update(values)
        if self.live is not None:
            self.live.update(self._table(), refresh=True)

    def _table(self) -> Table:
        table = Table(title="sweep", title_justify="left")
        for column, justify in (("grid", "left"), ("seed", "right"), ("state", "left"), ("episodes", "right"),
                                ("success", "right"), ("", "left")):
            table.add_column(column, justify=justify)
        style = {"finished": "green", "failed": "red", "running": "yellow"}
        for row in self.rows.values():
            state = row["state"]
            table.add_row(escape(self.describe(row["trial"].config)), str(row["trial"].seed),
                          f"[{style[state]}]{state}[/]" if state in style else state, row["episodes"],
                          row["success"], escape(row["note"]))
        return table

    def stop(self) -> None:
        if self.live is not None:
            self.live.stop()


def sweep_tables(document: dict, describe, folder) -> None:
    """The finished sweep: one line per trial (its policy relative to the sweep's `folder`), then one
    per combination, ranked."""
    import os

    trials = Table(title="trials", title_justify="left")
    for column, justify in (("grid", "left"), ("seed", "right"), ("success", "right"), ("duration", "right"),
                            ("training", "right"), ("env steps/s", "right"), ("policy or error", "left")):
        trials.add_column(column, justify=justify)
    for t in document["trials"]:
        failed = t.get("success_rate") is None
        trials.add_row(escape(describe(t["config"])), str(t["seed"]),
                       "[red]failed[/]" if failed else f"{t['success_rate']:.0%}",
                       _seconds(t.get("mean_duration_s")), _seconds(t.get("train_wall_s"), 0),
                       "-" if not t.get("env_steps_per_s") else f"{t['env_steps_per_s']:.1f}",
                       escape(t["error"] if failed else os.path.relpath(t["policy"], folder)))
    console.print(trials)
    groups = Table(title="combinations (best first)", title_justify="left")
    for column, justify in (("rank", "right"), ("grid", "left"), ("seeds", "right"), ("median", "right"),
                            ("worst", "right"), ("best", "right"), ("duration", "right"), ("training", "right"),
                            ("env steps/s", "right")):
        groups.add_column(column, justify=justify)
    for g in document["groups"]:
        seeds = f"{len(g['seeds'])}" + (f" ({len(g['failed'])} failed)" if g["failed"] else "")
        groups.add_row("-" if g["rank"] is None else str(g["rank"]), escape(describe(g["config"])), seeds,
                       _percent(g["median"]), _percent(g["worst"]), _percent(g["best"]),
                       _seconds(g["mean_duration_s"]), _seconds(g["train_wall_s"], 0),
                       "-" if not g["env_steps_per_s"] else f"{g['env_steps_per_s']:.1f}")
    console.print(groups)


def _percent(value) -> str:
    return "-" if value is None else f"{value:.0%}"


def _seconds(value, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f} s"
