"""Makes the pictures of docs/tools.md from the project's own commands (run from the repository root):

    python docs/figures/pictures.py      # or: make pictures

the net of skills/han_modular_plus.mpnet, the trace plot, one frame of the recording and a screenshot of
the HTML report of one run of it (seed 1), taken with headless chromium.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio

HERE = Path(__file__).parent
ROOT = HERE.parents[1]
SKILL = ROOT / "skills" / "han_modular_plus.mpnet"
OUT = ROOT / "out" / "pictures"


def amp_run(*args: str) -> None:
    subprocess.run([sys.executable, "-c", "from amp_dsl.cli import main; main()", *args], check=True, cwd=ROOT)


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    amp_run("graph", str(SKILL), "--format", "png", "-o", str(HERE / "net_han_modular_plus.png"))
    amp_run("run", str(SKILL), "--seed", "1", "--trace", str(OUT), "--record", str(OUT / "run.gif"),
            "--report", str(OUT / "report.html"))
    shutil.copy(OUT / "episode_0.png", HERE / "trace_han_modular_plus.png")
    frames = iio.imread(OUT / "run.gif", index=None)
    iio.imwrite(HERE / "recording_frame.png", frames[min(60, len(frames) - 1), :, :, :3])  # 2.4 s: inserting
    browser = next(filter(None, map(shutil.which, ("chromium", "chromium-browser", "google-chrome"))), None)
    if browser is None:
        sys.exit("no chromium for the report's screenshot (apt-get install chromium)")
    subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                    "--window-size=1300,1500", f"--screenshot={HERE / 'report.png'}", (OUT / "report.html").as_uri()],
                   check=True, capture_output=True)
    print(f"wrote the pictures into {HERE}")


if __name__ == "__main__":
    main()
