"""Check time for skills of 10, 100 and 1000 primitives, and the start-up of `amp-run check`.

Prints a Markdown table and writes `benchmarks/results/check_speed.json`.
Times are the best of several runs (the machine is shared); the growth
ratios compare runs of this one invocation.

    python benchmarks/check_speed.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from skillgen import chain_skill  # noqa: E402

from amp_dsl.pipeline import check_text  # noqa: E402

SIZES = (10, 100, 1000)
RESULTS = Path(__file__).parent / "results"


def best_of(repeat: int, fn) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def cli_seconds(path: Path, repeat: int) -> float:
    def run():
        done = subprocess.run([sys.executable, "-m", "amp_dsl.cli", "check", str(path)], capture_output=True)
        if done.returncode != 0:
            raise SystemExit(f"amp-run check {path} failed:\n{done.stdout.decode()}{done.stderr.decode()}")
    return best_of(repeat, run)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    check_text(chain_skill(2))  # build the parser once, as a running process would have
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for size in SIZES:
            text = chain_skill(size)
            assert check_text(text, "<bench>").ok, f"generated skill of {size} primitives does not check"
            in_process = best_of(args.repeat, lambda: check_text(text, "<bench>"))
            path = Path(tmp) / f"chain_{size}.mpnet"
            path.write_text(text, encoding="utf-8")
            rows.append({"primitives": size, "lines": len(text.splitlines()), "check_s": in_process,
                         "cli_s": cli_seconds(path, max(1, args.repeat // 2))})
        small = Path(tmp) / "small.mpnet"
        small.write_text(chain_skill(1), encoding="utf-8")
        startup = cli_seconds(small, args.repeat)
    for row in rows:
        row["cli_beyond_start_s"] = row["cli_s"] - startup
    growth = rows[2]["check_s"] / rows[1]["check_s"]
    result = {"rows": rows, "startup_small_file_s": startup, "growth_100_to_1000": growth}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "check_speed.json").write_text(json.dumps(result, indent=2) + "\n")
    print("| primitives | lines | check (in process) | `amp-run check` | beyond start-up |")
    print("|---:|---:|---:|---:|---:|")
    for row in rows:
        print(f"| {row['primitives']} | {row['lines']} | {row['check_s']:.3f} s | {row['cli_s']:.3f} s "
              f"| {row['cli_beyond_start_s']:.3f} s |")
    print(f"\nstart-up of `amp-run check` on a one-primitive file: {startup:.3f} s")
    print(f"growth 100 -> 1000 primitives: {growth:.1f}x the time for 10x the primitives")


if __name__ == "__main__":
    main()
