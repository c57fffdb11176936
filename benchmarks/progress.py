"""What the user's first run costs: the progress line's overhead, and the quick-start scene's
first run cold and from the compilation cache.

``python benchmarks/progress.py [--repeats N]`` writes ``benchmarks/results/progress.json``:

* **Progress overhead.** The quick-start scene (examples/bipendulum.toml, 1000 time steps) solved
  in this process with the command line's progress line drawn on a pseudo-terminal (redrawn every
  second by its ticker thread) and with no progress at all, alternated ``--repeats`` times after one
  warm-up solve (programs compiled). Reported: the median run time of each, their ratio, and the
  time spent inside the progress code itself (the callback and every redraw, timed), as a
  fraction of the run — the second is the overhead without the run-to-run noise.
* **First run, cold and warm.** ``beamjax run examples/bipendulum.toml -o ...`` in fresh processes
  with an empty cache folder (``BEAMJAX_CACHE_DIR``), then again with the folder the first run
  filled: the wall time of the whole process and the compile and run seconds it reports.

The machine's load average is recorded with the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import pty
import statistics
import subprocess
import sys
import tempfile
import threading
import time

import h5py

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCENE = ROOT / "examples" / "bipendulum.toml"


def progress_overhead(repeats: int) -> dict:
    import beamjax.cli as cli
    from beamjax.api import solve
    from beamjax.scene import load_scene

    scene = load_scene(SCENE)
    solve(scene)  # compile
    master, slave = pty.openpty()
    stream = os.fdopen(slave, "w")

    def drain():  # read the terminal's side, so that the redraws never block on a full buffer
        while True:
            os.read(master, 1 << 16)

    threading.Thread(target=drain, daemon=True).start()
    inside = [0.0]

    class Timed(cli._ProgressLine):
        def show(self, force=False):
            t = time.perf_counter()
            super().show(force)
            inside[0] += time.perf_counter() - t

        def __call__(self, p):
            t = time.perf_counter()
            super().__call__(p)
            inside[0] += time.perf_counter() - t

    with_line, without, fractions = [], [], []
    for _ in range(repeats):
        line = Timed(stream=stream)
        assert line.tty
        inside[0] = 0.0
        with line:
            r = solve(scene, progress=line)
        with_line.append(r.run_seconds)
        fractions.append(inside[0] / r.run_seconds)
        without.append(solve(scene).run_seconds)
    return {"run_seconds_with_progress": statistics.median(with_line),
            "run_seconds_without": statistics.median(without),
            "ratio": statistics.median(with_line) / statistics.median(without),
            "time_inside_progress_fraction": max(fractions),
            "repeats": repeats}


def first_runs() -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, BEAMJAX_CACHE_DIR=os.path.join(tmp, "cache"))
        env.pop("XLA_FLAGS", None)
        for name in ("cold", "warm"):
            h5 = os.path.join(tmp, f"{name}.h5")
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "beamjax.cli", "run", str(SCENE), "-o", h5, "--quiet"],
                           check=True, env=env, cwd=ROOT, stdout=subprocess.DEVNULL)
            wall = time.perf_counter() - t
            with h5py.File(h5) as f:
                out[name] = {"process_seconds": wall, "compile_seconds": float(f.attrs["compile_seconds"]),
                             "run_seconds": float(f.attrs["run_seconds"])}
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    load = os.getloadavg()
    result = {"date": time.strftime("%Y-%m-%d"), "cpus": os.cpu_count(), "load_before": load,
              "progress": progress_overhead(args.repeats), "first_run": first_runs(),
              "load_after": os.getloadavg()}
    print(json.dumps(result, indent=2))
    path = ROOT / "benchmarks" / "results" / "progress.json"
    path.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
