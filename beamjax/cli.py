"""The ``beamjax`` command line (scene files: docs/scenes.md)::

    beamjax run SCENE.toml [-o RESULTS.h5] [--plot OUT.png] [--resume] [--quiet]
                                             # solve; progress on stderr, summary on stdout;
                                             # the plot after the run
    beamjax check SCENE.toml                 # validate only
    beamjax info RESULTS.h5 [--scene]        # what a results file holds
    beamjax plot RESULTS.h5 -o OUT.png       # tip displacements (and energies) vs time / load
                                            # factor, or mode shapes; a sweep file: --y DATASET[INDEX]
                                            # against the swept values (docs/plots.md)
    beamjax animate RESULTS.h5 -o OUT.gif    # the deformed beams in 3-D over time (.mp4 with ffmpeg)
    beamjax sweep SCENE.toml --set PATH=VALUES [--set ...] -o SWEEP.h5   # many designs (vmap),
                                            # [--devices N]: sharded over N CPU devices (one per core)
    beamjax optimize SCENE.toml --objective "minimize DATASET[INDEX]" --vary PATH[=LO:HI] ...
                                            # [--constraint "EXPR <= V"] [--starts K] -o OPT.toml

``--set`` values: ``start:stop:num`` (a linspace) or a JSON list (of numbers, or of arrays of the
input's shape); several ``--set`` options form the outer product (``beamjax.design.grid``). A
vector input (e.g. ply angles) swept with ``start:stop:num`` gets the same value in every entry.
``--objective``: ``minimize`` or ``maximize``, then a results dataset and a numpy-style integer
index, e.g. ``"maximize beams/box/rotation[-1,-1,0]"`` (the last stored step's tip twist);
``abs(...)`` around the dataset reference is allowed.

Exit status: 0 success, 2 invalid scene or unreadable file (message on stderr, no traceback),
1 solver failure (the failed load step and its residual history on stderr; the steps up to the
failure are kept in the results file).

Exit status 130 / 143: a run stopped by SIGINT (Ctrl-C) / SIGTERM after its current chunk, with
its summary; ``beamjax run SCENE.toml -o RESULTS.h5 --resume`` continues it (docs/running.md).
Progress on stderr: a line redrawn at least once a second on a terminal, plain lines otherwise,
none with ``--quiet``.

Compiled programs are kept in JAX's persistent compilation cache (``~/.cache/beamjax/xla``;
``BEAMJAX_CACHE_DIR`` moves it, ``BEAMJAX_CACHE=off`` disables it) and the solver programs'
exported form in its ``programs`` folder, so repeated runs of scenes of the same structure skip
tracing and compiling them.

``run`` first prints, for every section of the scene, the 9x9 section stiffness 𝔻 ((F13)/(F14e)
of docs/formulation.md) about the mass centre, the mass m and inertia J per unit length (F15), the effective
stiffnesses (1/(𝔻_6^-1)_ii of the 6x6 linear block) and which linear couplings are present.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import time
import tomllib

import equinox as eqx
import numpy as np

from .api import SolverError, solve
from .io.hdf5 import describe_file
from .scene import SceneError, load_scene

__all__ = ["main", "section_summary", "solve_summary", "static_summary", "dynamic_summary",
           "modal_summary"]

STRAIN_NAMES = ("ε", "κ2", "κ3", "γ2", "γ3", "κ1", "χ2", "χ3", "χ23")
# linear couplings of the 6x6 block (ε, κ2, κ3, γ2, γ3, κ1): words -> entries
COUPLINGS = (
    ("extension–bending", ((0, 1), (0, 2))),
    ("extension–shear", ((0, 3), (0, 4))),
    ("extension–twist", ((0, 5),)),
    ("bending–bending (product of inertia)", ((1, 2),)),
    ("bending–shear", ((1, 3), (1, 4), (2, 3), (2, 4))),
    ("bending–twist", ((1, 5), (2, 5))),
    ("shear–shear", ((3, 4),)),
    ("shear–twist (shear centre off the pole)", ((3, 5), (4, 5))),
)
# coupling coefficients |D_ij| / sqrt(D_ii D_jj) below this are round-off, reported as absent
COUPLING_FLOOR = 1e-9
# printed entries below this fraction of sqrt(D_ii D_jj) (or of max|D|) are round-off, shown as 0
PRINT_FLOOR = 1e-12


def _e(x) -> str:
    return f"{float(x):.4e}"


def _scale(D: np.ndarray) -> np.ndarray:
    """sqrt(|D_ii D_jj|) per entry, or max|D| where that is zero."""
    d = np.sqrt(np.abs(np.diag(D)))
    s = np.outer(d, d)
    return np.where(s > 0, s, np.abs(D).max())


def cleaned(D: np.ndarray) -> np.ndarray:
    """D with round-off entries (|D_ij| < PRINT_FLOOR sqrt(|D_ii D_jj|)) set to 0 (for printing)."""
    D = np.asarray(D, dtype=float)
    return np.where(np.abs(D) < PRINT_FLOOR * _scale(D), 0.0, D) + 0.0  # + 0.0: no "-0"


def coupling_lines(D: np.ndarray) -> list[str]:
    """Plain-words list of the nonzero linear couplings of 𝔻 (9,9), with coupling coefficients
    c_ij = D_ij / sqrt(D_ii D_jj) (|c| < 1; 0 = uncoupled)."""
    D = np.asarray(D, dtype=float)
    c = D / _scale(D)
    lines = []
    for words, entries in COUPLINGS:
        found = [f"𝔻_{i}{j} = {_e(D[i, j])} (c = {c[i, j]:+.3g})" for i, j in entries
                 if abs(c[i, j]) > COUPLING_FLOOR]
        if found:
            lines.append(f"    {words}: " + ", ".join(found))
    return lines or ["    none: the linear 6x6 block is diagonal (extension, bending, shear and "
                     "twist are uncoupled)"]


@eqx.filter_jit
def _section_numbers(section):
    """(𝔻 (9,9), m, J (3,3), effective dict) of a section, in one compiled call."""
    m, J = section.mass()
    return section.stiffness(), m, J, section.effective()


def section_summary(name: str, spec, section) -> str:
    """Text block of one section: 𝔻 (9x9), m, J, effective stiffnesses and couplings."""
    D, m, J, eff = _section_numbers(section)
    D = cleaned(D)
    eff = {k: float(v) for k, v in eff.items()}
    opts = ", ".join(f"{k} = {v!r}" for k, v in spec.items() if k in ("torsion", "solid_torsion"))
    out = [f'section "{name}": {spec["shape"]}' + (f" ({opts})" if opts else ""),
           "  stiffness 𝔻 (9x9) about the mass centre, S = 𝔻 ε:"]
    out.append("      " + "".join(f"{s:>12}" for s in STRAIN_NAMES))
    for i, s in enumerate(STRAIN_NAMES):
        out.append(f"  {s:>4}" + "".join(f"{D[i, j]:12.4e}" for j in range(9)))
    Jm = cleaned(J)
    out.append(f"  mass m = {_e(m)} per unit length")
    out.append("  inertia J (material frame, per unit length) = ["
               + "; ".join(" ".join(_e(x) for x in row) for row in Jm) + "]")
    out.append("  effective (1/(𝔻_6^-1)_ii): EA = {EA}, GA2 = {GA2}, GA3 = {GA3}, GJ = {GJ}, "
               "EI2 = {EI2}, EI3 = {EI3}".format(**{k: _e(v) for k, v in eff.items()}))
    out.append("  linear couplings:")
    out += coupling_lines(D)
    return "\n".join(out)


def _scene_of(results) -> dict:
    try:
        return tomllib.loads(results.scene) if results.scene else {}
    except tomllib.TOMLDecodeError:
        return {}


def _joint_lines(results) -> list[str]:
    kinds = [j.get("kind", "?") for j in _scene_of(results).get("joints", [])]
    out = []
    i = 0
    while f"joints/{i}/force" in results:
        f = np.asarray(results[f"joints/{i}/force"])
        if len(f):
            kind = kinds[i] if i < len(kinds) else "joint"
            out.append(f"    joint {i} ({kind}): kλ = [{', '.join(_e(x) for x in f[-1])}]")
        i += 1
    if out:
        out.insert(0, "  joint forces kλ at the last stored step (the force on node b is −Bᵀkλ; "
                      "position rows: −kλ):")
    return out


def _timing_lines(results, output) -> list[str]:
    out = [f"  time: compile {results.compile_seconds:.2f} s, run {results.run_seconds:.2f} s"]
    if output is not None:
        out.append(f"  results: {output}")
    return out


def static_summary(results, output=None) -> str:
    """Text block of a static solve: steps, iterations, residual, tip displacements, timings."""
    it = np.asarray(results["solver/iterations"])
    res = np.asarray(results["solver/residual"])
    t = np.asarray(results["time"])
    out = [f"solve: {results.status}: {results.message}",
           f"  stored steps: {len(t)} (load factor {t[0]:.4g} to {t[-1]:.4g}); Newton iterations "
           f"of the stored steps: {' '.join(str(int(i)) for i in it)}",
           f"  final relative residual: {res[-1]:.3e}",
           "  tip displacement u = x - X of each stored beam (last node, last stored step):"]
    for b in results.beams:
        u = np.asarray(results[f"beams/{b}/x"])[-1, -1] - np.asarray(results[f"beams/{b}/X"])[-1]
        out.append(f"    {b}: u = [{', '.join(_e(x) for x in u)}], |u| = {_e(np.linalg.norm(u))}")
    return "\n".join(out + _joint_lines(results) + _timing_lines(results, output))


def dynamic_summary(results, output=None) -> str:
    """Text block of a transient solve: steps, Newton iterations per step, residuals, the final tip
    position of each stored beam, the energy balance, joint forces and timings."""
    every = int(_scene_of(results).get("output", {}).get("every", 1))
    it = np.asarray(results["solver/iterations"])
    res = np.asarray(results["solver/residual"])
    t = np.asarray(results["time"])
    n_steps = (len(t) - 1) * every
    per_step = it[1:].sum() / n_steps if n_steps else 0.0
    per_stored = it[1:] / every if n_steps else np.zeros(1)
    out = [f"solve: {results.status}: {results.message}",
           f"  time steps: {n_steps} (t = {t[0]:.4g} to {t[-1]:.4g}), stored: {len(t)} "
           f"(every {every}); Newton iterations per time step: {per_step:.2f} on average, "
           f"{per_stored.min():.2f} to {per_stored.max():.2f} (stored steps)",
           f"  relative residual of the stored steps: at most {res.max():.3e}, last {res[-1]:.3e}",
           f"  final tip position x of each stored beam (last node, t = {t[-1]:.4g}) and its "
           f"displacement u = x - X:"]
    for b in results.beams:
        x = np.asarray(results[f"beams/{b}/x"])[-1, -1]
        u = x - np.asarray(results[f"beams/{b}/X"])[-1]
        out.append(f"    {b}: x = [{', '.join(_e(v) for v in x)}], u = "
                   f"[{', '.join(_e(v) for v in u)}]")
    K = np.asarray(results["energy/kinetic"])
    E = K + np.asarray(results["energy/strain"]) + np.asarray(results["energy/potential"])
    scale = np.max(K) if np.max(K) > 0 else 1.0
    out.append(f"  energy balance E = kinetic + strain + potential (gravity, dead loads): initial "
               f"{_e(E[0])}, final {_e(E[-1])}; E_final - E_initial = {_e(E[-1] - E[0])} = "
               f"{100 * (E[-1] - E[0]) / scale:+.3f} % of the largest kinetic energy {_e(scale)} "
               f"(ρ∞ < 1 dissipates; with time-dependent loads E is not conserved)")
    return "\n".join(out + _joint_lines(results) + _timing_lines(results, output))


def modal_summary(results, output=None) -> str:
    """Text block of a modal analysis: the frequencies and timings."""
    f = np.asarray(results["modal/frequencies"])
    out = [f"solve: {results.status}: modal analysis, {len(f)} modes",
           "  mode  frequency (Hz)   period (s)"]
    for k, fk in enumerate(f):
        out.append(f"  {k + 1:4d}  {fk:14.6g}   " + (f"{1.0 / fk:10.4g}" if fk > 0 else
                                                       "         —   rigid-body mode (0 Hz)"))
    if results.n_steps:
        out.append("  about the static state at load factor "
                   f"{np.asarray(results['time'])[-1]:.4g} (stored as step 0)")
    return "\n".join(out + _timing_lines(results, output))


def solve_summary(results, output=None) -> str:
    """Text block of a solve (static, dynamic or modal, by ``results.analysis``), and its
    warnings (`beamjax.results.Results.warnings`)."""
    if results.analysis == "dynamic":
        text = dynamic_summary(results, output)
    elif results.analysis == "modal" and "modal/frequencies" in results:
        text = modal_summary(results, output)
    elif results.n_steps == 0:
        text = f"solve: {results.status}: {results.message}"
    else:
        text = static_summary(results, output)
    return "\n".join([text] + [f"  warning: {w}" for w in results.warnings])


class _ProgressLine:
    """The progress of a run on stderr, from the `beamjax.api.Progress` events of `solve`.

    On a terminal, one line redrawn in place at least once a second of wall time (a ticker thread
    keeps the elapsed time and the ETA moving however long a chunk takes): the phase, simulated
    time or load factor, steps per second, Newton iterations per step and the ETA (the remaining
    steps at the rate of the steps so far), cut to the terminal's width. Elsewhere (a log file, a
    pipe), plain lines: the first of each phase, then at most one every ``PLAIN_EVERY`` seconds,
    and the last state when the run ends. ``quiet``: nothing."""

    PLAIN_EVERY = 5.0

    def __init__(self, stream=None, quiet: bool = False, cache: str | None = None):
        import threading

        self.stream = sys.stderr if stream is None else stream
        self.quiet, self.cache = quiet, cache
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.last = None  # the last Progress
        self.run_start = None  # wall time of the first running event
        self.printed = -math.inf
        self.shown = None  # the last Progress printed
        self.announced = set()  # the phases whose first line is out
        self.width = 0
        self.lock = threading.Lock()
        self.done = threading.Event()
        self.ticker = None
        self.phase_start = time.perf_counter()

    def text(self) -> str:
        p = self.last
        if p.phase == "compiling":
            where = (f"; a later run of this scene structure loads them from {self.cache}"
                     if self.cache else "")
            took = f" ({time.perf_counter() - self.phase_start:.0f} s)" if self.tty else ""
            return f"compiling the {p.analysis} solver programs{took}{where}"
        frac = p.done / p.total if p.total else 1.0
        ran = max(time.perf_counter() - self.run_start, 1e-9)
        rate = p.steps / ran
        eta = (p.total - p.done) / rate if rate > 0 else math.inf
        what = f"t = {p.t:.4g}/{p.t_end:.4g} s" if p.analysis == "dynamic" else f"load {p.t:.4g}"
        per = p.iterations / p.steps if p.steps else 0.0
        return (f"{what} [{100 * frac:3.0f} %] step {p.done}/{p.total}, {rate:.3g} steps/s, "
                f"{per:.2f} Newton it./step, ETA {_duration(eta)}")

    def show(self, force: bool = False) -> None:
        with self.lock:
            if self.quiet or self.last is None:
                return
            now = time.perf_counter()
            if self.tty:
                line = self.text()[:shutil.get_terminal_size().columns - 1]
                self.stream.write("\r" + line + " " * max(self.width - len(line), 0))
                self.width = len(line)
            elif ((force or now - self.printed >= self.PLAIN_EVERY) and self.last is not self.shown
                  and (self.last.phase != "running" or self.last.steps)):
                self.stream.write(self.text() + "\n")
            else:
                return
            self.printed, self.shown = now, self.last
            self.stream.flush()

    def __call__(self, p) -> None:
        if self.last is None or self.last.phase != p.phase:
            self.phase_start = time.perf_counter()
        if p.phase == "running" and self.run_start is None:
            self.run_start = time.perf_counter()  # the programs are ready: steps are timed from here
        # the first line of each phase at once (of the running phase, the first with a step done)
        first = (p.phase != "running" or p.steps > 0) and p.phase not in self.announced
        if first:
            self.announced.add(p.phase)
        self.last = p
        self.show(force=first)

    def _tick(self) -> None:
        while not self.done.wait(1.0):
            self.show()

    def __enter__(self):
        import threading

        if not self.quiet:
            if self.tty:
                self.ticker = threading.Thread(target=self._tick, daemon=True)
                self.ticker.start()
        return self

    def __exit__(self, *exc):
        self.done.set()
        if self.ticker is not None:
            self.ticker.join()
        if not self.quiet and self.last is not None and (self.last.phase != "running" or self.last.steps):
            self.show(force=True)
            if self.tty:
                self.stream.write("\n")
                self.stream.flush()
        return False


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    if seconds < 60:
        return f"{seconds:.0f} s"
    return f"{int(seconds // 60)} min {seconds % 60:02.0f} s"


class _Stop:
    """SIGINT and SIGTERM during a run: the first asks `solve` to stop after the current chunk
    (``stop()`` becomes true), a second SIGINT raises KeyboardInterrupt at once. Restores the
    previous handlers on exit. ``signal`` is the number of the first signal (None: none came)."""

    def __init__(self, stream=None):
        self.signal = None
        self.stream = sys.stderr if stream is None else stream
        self.previous = {}

    def __call__(self) -> bool:
        return self.signal is not None

    def _handle(self, signum, frame):
        import signal

        if self.signal is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.signal = signum
        name = signal.Signals(signum).name
        self.stream.write(f"\n{name}: stopping after the current chunk (Ctrl-C again stops at once)\n")
        self.stream.flush()

    def __enter__(self):
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self.previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc):
        import signal

        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        return False


def _exit_status(signum) -> int:
    """128 + the signal number: 130 for SIGINT, 143 for SIGTERM (the shells' convention)."""
    return 128 + int(signum)


def _run(args) -> int:
    import signal

    scene = load_scene(args.scene)
    for path in (args.output, args.plot):
        if path is not None and not os.path.isdir(os.path.dirname(os.path.abspath(path))):
            print(f"beamjax run: cannot write {path}: its folder does not exist", file=sys.stderr)
            return 2
    if args.resume and args.output is None:
        raise SceneError("--resume: give the results file of the run to continue with -o")
    for line in scene.warnings():
        print(f"beamjax run: warning: {line}", file=sys.stderr)
    sections = scene.sections()
    for name, sec in sections.items():
        print(section_summary(name, scene.structure["sections"][name], sec))
        print()
    sys.stdout.flush()
    line = _ProgressLine(quiet=args.quiet, cache=_cache_dir())
    stop = _Stop()
    try:
        with stop, line:
            results = solve(scene, output=args.output, progress=line, stop=stop, resume=args.resume)
    except SolverError as e:
        print(f"beamjax run: solver failure: {e}", file=sys.stderr)
        print(solve_summary(e.results, args.output))
        return 1
    except KeyboardInterrupt:
        kept = ""
        if args.output is not None and os.path.exists(args.output):
            kept = (f"; {args.output} keeps the steps of the chunks that finished "
                    f"(`beamjax run {args.scene} -o {args.output} --resume` continues)")
        print(f"beamjax run: interrupted{kept}", file=sys.stderr)
        return _exit_status(signal.SIGINT)
    print(solve_summary(results, args.output))
    if results.status == "interrupted":
        if args.output is not None:
            print(f"  continue with: beamjax run {args.scene} -o {args.output} --resume")
        return _exit_status(stop.signal or signal.SIGINT)
    if args.plot is not None:
        from .plot import plot

        print(f"  plot: {plot(results, args.plot)}")
    return 0


def _plot(args) -> int:
    """``beamjax plot`` and ``beamjax animate``."""
    from .plot import animate, plot

    try:
        if args.command == "animate":
            print(animate(args.results, args.output, frames=args.frames, fps=args.fps))
        else:
            print(plot(args.results, args.output, y=args.y))
    except OSError as e:
        print(f"beamjax {args.command}: {args.results}: cannot read an HDF5 results file ({e})",
              file=sys.stderr)
        return 2
    except ValueError as e:
        print(f"beamjax {args.command}: {args.results}: {e}", file=sys.stderr)
        return 2
    return 0


def _check(args) -> int:
    scene = load_scene(args.scene)  # refuses what cannot run (SceneError: exit status 2)
    for line in scene.warnings():
        print(f"beamjax check: warning: {line}", file=sys.stderr)
    print("OK")
    print(scene.describe())
    return 0


def _info(args) -> int:
    try:
        d = describe_file(args.results)
    except OSError as e:
        print(f"beamjax info: {args.results}: cannot read an HDF5 results file ({e})",
              file=sys.stderr)
        return 2
    print(f"{args.results}:")
    print("  attributes:")
    for key, value in d["attrs"].items():
        if key == "scene":
            n = len(str(value).splitlines())
            value = f"<TOML, {n} lines; " + ("printed below>" if args.scene else "--scene prints it>")
        elif isinstance(value, float):
            value = f"{value:.4g}"
        print(f"    {key}: {value}")
    print("  datasets:")
    for key, (shape, dtype) in d["datasets"].items():
        print(f"    /{key}  {shape}  {dtype}")
    if args.scene:
        print("  scene:")
        print(d["attrs"].get("scene", ""))
    return 0


def _set_values(scene, spec: str):
    """(path, (n, *shape) values) of one ``--set PATH=VALUES`` option."""
    import json

    if "=" not in spec:
        raise SceneError(f"--set {spec!r}: expected PATH=VALUES, e.g. laminates.skin.angles=0:90:10")
    path, text = spec.split("=", 1)
    shape = tuple(np.shape(scene.get(path)))
    if text.count(":") == 2 and not text.lstrip().startswith("["):
        try:
            lo, hi, num = text.split(":")
            vals = np.linspace(float(lo), float(hi), int(num))
        except ValueError:
            raise SceneError(f"--set {path}: {text!r} is not start:stop:num") from None
        return path, np.broadcast_to(vals.reshape((-1,) + (1,) * len(shape)), (len(vals),) + shape).copy()
    try:
        vals = np.asarray(json.loads(text), float)
    except (ValueError, TypeError):
        raise SceneError(f"--set {path}: {text!r} is neither start:stop:num nor a JSON list") from None
    if vals.ndim == len(shape) and shape:
        vals = vals[None]
    if vals.shape[1:] != shape:
        if vals.ndim == 1 and shape:
            vals = np.broadcast_to(vals.reshape((-1,) + (1,) * len(shape)), (len(vals),) + shape).copy()
        else:
            raise SceneError(f"--set {path}: each value needs shape {shape}; "
                             f"got values of shape {vals.shape}")
    return path, vals


def _distributed() -> None:
    """``jax.distributed.initialize`` from BEAMJAX_COORDINATOR / BEAMJAX_NUM_PROCESSES /
    BEAMJAX_PROCESS_ID, when they are set (a multi-host sweep; see beamjax.design)."""
    coord = os.environ.get("BEAMJAX_COORDINATOR")
    if coord:
        import jax

        jax.distributed.initialize(coordinator_address=coord,
                                   num_processes=int(os.environ["BEAMJAX_NUM_PROCESSES"]),
                                   process_id=int(os.environ["BEAMJAX_PROCESS_ID"]))


def _cpu_devices(n) -> None:
    """Split the host CPU into ``n`` XLA devices (default: one per core this process may use), so
    that a sweep's batch is sharded over all cores: XLA:CPU runs one batched program on about one
    thread. Only possible before JAX starts its backend, and left to the user when XLA_FLAGS sets
    a device count; by default one device per process in a multi-process sweep (BEAMJAX_COORDINATOR:
    one process per core is the layout chosen); accelerators are not affected."""
    from jax._src import xla_bridge

    if n is not None and n < 1:
        raise SceneError(f"--devices = {n}: need an integer >= 1")
    flags = os.environ.get("XLA_FLAGS", "")
    if ("xla_force_host_platform_device_count" in flags or xla_bridge.backends_are_initialized()
            or (n is None and os.environ.get("BEAMJAX_COORDINATOR"))):
        return
    if n is None:
        n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={n}".strip()


def _sweep(args) -> int:
    import jax

    from ._version import __version__
    from .design import grid, sweep
    from .io.hdf5 import write_sweep

    _cpu_devices(args.devices)
    _distributed()
    scene = load_scene(args.scene)
    if not args.set:
        raise SceneError("--set: give at least one PATH=VALUES to sweep")
    axes = dict(_set_values(scene, s) for s in args.set)
    values = grid(axes) if len(axes) > 1 else axes
    out = sweep(scene, values, batch_size=args.batch_size)
    ok = out.data["solver/converged"].reshape(out.n_designs, -1).all(axis=1)
    print(f"swept {out.n_designs} designs ({', '.join(axes)}) on {out.devices} device(s) in "
          f"{out.seconds:.2f} s; {int(ok.sum())} converged")
    if args.output and jax.process_index() == 0:
        write_sweep(args.output, out.values, out.data,
                    {"beamjax_version": __version__, "jax_version": jax.__version__,
                     "scene": scene.to_toml(), "analysis": scene.analysis_kind,
                     "precision": scene.precision, "status": "success" if ok.all() else "failed",
                     "run_seconds": out.seconds})
        print(f"  results: {args.output}")
    return 0 if ok.all() else 1


def parse_objective(text: str):
    """``"minimize|maximize [abs|max|min(]DATASET[INDEX][)]"`` -> objective(results) to minimise."""
    import re

    m = re.fullmatch(r"\s*(minimize|maximize)\s+" + _EXPRESSION + r"\s*", text)
    if m is None or bool(m.group(2)) != bool(m.group(5)):
        raise SceneError(f"--objective {text!r}: expected \"minimize DATASET[INDEX]\" or \"maximize "
                         f"DATASET[INDEX]\" (optionally inside abs(), max() or min()), e.g. "
                         f"\"maximize beams/box/rotation[-1,-1,0]\"")
    sense, reduction, key, index = m.group(1), m.group(2), m.group(3), m.group(4)
    read, _ = _reader(key, index, reduction, "--objective")

    def objective(results):
        v = read(results)
        return v if sense == "minimize" else -v

    return objective


_REDUCTIONS = ("abs", "max", "min")
_EXPRESSION = r"(?:(abs|max|min)\()?\s*([\w/.-]+)\s*(\[[-\d,\s]*\])?\s*(\))?"


def _reader(key: str, index, reduction, where: str):
    """``results -> value`` of ``reduction(results[key][index])``."""
    idx = tuple(int(i) for i in index.strip("[]").split(",") if i.strip()) if index else ()

    def read(results):
        import jax.numpy as jnp

        if key not in results:
            raise SceneError(f"{where}: {key!r} is not a results dataset; "
                             f"datasets: {', '.join(results.keys())}")
        v = results[key][idx]
        return {"abs": jnp.abs, "max": jnp.max, "min": jnp.min, None: lambda a: a}[reduction](v)

    return read, idx


def parse_constraint(text: str):
    """``"[abs|max|min(]DATASET[INDEX][)] <= VALUE"`` (or ``>=``) -> a
    :class:`~beamjax.design.Constraint`; a ``modal/...`` dataset is read from a modal solve of the
    same design (with enough modes for the index)."""
    import re

    from .design import Constraint

    m = re.fullmatch(r"\s*" + _EXPRESSION + r"\s*(<=|>=)\s*([-+.\deE]+)\s*", text)
    if m is None or bool(m.group(1)) != bool(m.group(4)):
        raise SceneError(f"--constraint {text!r}: expected \"DATASET[INDEX] <= VALUE\" or \">= VALUE\", "
                         f"optionally inside abs(), max() or min(), e.g. "
                         f"\"max(beams/spar/failure/tsai_wu[-1]) <= 1\" or \"modal/frequencies[0] >= 5\"")
    reduction, key, index, _, sense, value = m.groups()
    try:
        bound = float(value)
    except ValueError:
        raise SceneError(f"--constraint {text!r}: {value!r} is not a number") from None
    read, idx = _reader(key, index, reduction, "--constraint")
    analysis = None
    if key.startswith("modal/"):
        analysis = {"kind": "modal", "modes": max(abs(idx[0]) + (idx[0] >= 0), 1) if idx else 6}
    side = {"upper": bound} if sense == "<=" else {"lower": bound}
    return Constraint(lambda results: read(results), analysis=analysis, name=text.strip(), **side)


def _optimize(args) -> int:
    from .design import optimize

    scene = load_scene(args.scene)
    objective = parse_objective(args.objective)
    constraints = [parse_constraint(c) for c in args.constraint or ()]
    variables = {}
    for spec in args.vary:
        path, _, bounds = spec.partition("=")
        scene.get(path)
        if bounds:
            try:
                lo, hi = (float(b) if b.strip() else None for b in bounds.split(":"))
            except ValueError:
                raise SceneError(f"--vary {spec!r}: bounds are LO:HI, "
                                 f"e.g. laminates.skin.angles=-90:90") from None
            variables[path] = (lo, hi)
        else:
            variables[path] = None

    def report(k, values, x):
        shown = f"{values[0]:.8g}" if len(values) == 1 else f"best of {len(values)} starts {min(values):.8g}"
        print(f"iteration {k}: objective {shown}", file=sys.stderr, flush=True)

    if args.starts < 1:
        raise SceneError(f"--starts {args.starts}: need an integer >= 1")
    out = optimize(scene, objective, variables, max_steps=args.max_steps, callback=report,
                   starts=args.starts, seed=args.seed, constraints=constraints)
    print(out.report())
    if args.output:
        with open(args.output, "w") as f:
            f.write(out.scene.to_toml())
        state = "optimised" if out.converged else "best (not converged)"
        print(f"  {state} scene: {args.output}")
    return 0 if out.converged else 1


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="beamjax", description="Composite beam scenes: solve, check, "
                                "inspect results.")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="solve a scene; summary on stdout, progress on stderr")
    r.add_argument("scene", help="scene TOML file")
    r.add_argument("-o", "--output", default=None, help="HDF5 results file to write (with an XDMF "
                   ".xmf sidecar); default: none")
    r.add_argument("--plot", default=None, metavar="PNG", help="after the run, write this PNG "
                   "(tip displacements, or mode shapes of a modal analysis)")
    r.add_argument("--resume", action="store_true", help="continue the stopped or failed run in the "
                   "-o file from its last finished chunk (the scene must be the one it holds, up to "
                   "analysis.tolerance, max_iterations, max_cuts and newton)")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress line on stderr")
    r.set_defaults(fn=_run)
    c = sub.add_parser("check", help="validate a scene")
    c.add_argument("scene", help="scene TOML file")
    c.set_defaults(fn=_check)
    i = sub.add_parser("info", help="describe a results file")
    i.add_argument("results", help="HDF5 results file")
    i.add_argument("--scene", action="store_true", help="also print the scene TOML stored in it")
    i.set_defaults(fn=_info)
    pl = sub.add_parser("plot", help="plot a results file: tip displacements (and energies) vs time "
                        "(or load factor), or mode shapes; or a sweep file's output vs the swept values")
    pl.add_argument("results", help="HDF5 results file or sweep file")
    pl.add_argument("-o", "--output", required=True, metavar="PNG", help="PNG file to write")
    pl.add_argument("--y", default=None, metavar="DATASET[INDEX]",
                    help='sweep files: the output to plot, e.g. "beams/b/rotation[-1,-1,0]" (default: '
                         "the frequencies of a modal sweep, else the tip displacements)")
    pl.set_defaults(fn=_plot)
    an = sub.add_parser("animate", help="animate the deformed beams of a results file in 3-D")
    an.add_argument("results", help="HDF5 results file (static or dynamic)")
    an.add_argument("-o", "--output", required=True, metavar="GIF", help=".gif (or .mp4, needs ffmpeg)")
    an.add_argument("--frames", type=int, default=60, help="at most this many frames (default 60)")
    an.add_argument("--fps", type=float, default=15.0, help="frames per second (default 15)")
    an.set_defaults(fn=_plot)
    sw = sub.add_parser("sweep", help="solve many designs at once (vmap, sharded over devices)")
    sw.add_argument("scene", help="scene TOML file")
    sw.add_argument("--set", action="append", default=[], metavar="PATH=VALUES",
                    help="a numeric key path and its values: start:stop:num or a JSON list; repeat "
                    "for an outer product")
    sw.add_argument("-o", "--output", default=None, help="HDF5 file of the sweep")
    sw.add_argument("--batch-size", type=int, default=None, help="designs per compiled batch")
    sw.add_argument("--devices", type=int, default=None,
                    help="CPU devices to shard the batch over (default: one per core this process "
                         "may use; ignored when XLA_FLAGS sets a device count or JAX has started)")
    sw.set_defaults(fn=_sweep)
    op = sub.add_parser("optimize", help="minimise an objective of the results over design inputs")
    op.add_argument("scene", help="scene TOML file")
    op.add_argument("--objective", required=True, help='e.g. "maximize beams/box/rotation[-1,-1,0]"')
    op.add_argument("--vary", action="append", required=True, metavar="PATH[=LO:HI]",
                    help="a design variable (numeric key path) and optional bounds; repeatable")
    op.add_argument("--max-steps", type=int, default=100, help="iteration limit per start (default 100)")
    op.add_argument("--starts", type=int, default=1,
                    help="optimise from this many starts at once: the scene's values and random ones "
                         "(default 1)")
    op.add_argument("--seed", type=int, default=0, help="seed of the random starts (default 0)")
    op.add_argument("--constraint", action="append", metavar='"EXPR <= VALUE"',
                    help='an inequality constraint on a results dataset, e.g. '
                         '"max(beams/b/failure/tsai_wu[-1]) '
                         '<= 1" or "modal/frequencies[0] >= 5" (a modal solve of the design); repeatable')
    op.add_argument("-o", "--output", default=None,
                    help="write the best design as a TOML scene here (also when not converged; "
                         "exit status 1 then)")
    op.set_defaults(fn=_optimize)
    return p


def _cache_dir():
    """The folder of the command line's compilation cache, or None when it is off:
    $BEAMJAX_CACHE_DIR, else $XDG_CACHE_HOME/beamjax/xla, else ~/.cache/beamjax/xla;
    ``BEAMJAX_CACHE=off`` (or ``BEAMJAX_CACHE_DIR=off``) turns it off."""
    path = os.environ.get("BEAMJAX_CACHE_DIR")
    if os.environ.get("BEAMJAX_CACHE", "").lower() in ("off", "0", "no", "false") or path == "off":
        return None
    if not path:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        path = os.path.join(base, "beamjax", "xla")
    return path


def _compilation_cache():
    """JAX's persistent compilation cache for the command line, and the store of exported solver
    programs in its ``programs`` folder (returned; None when off): a second run of a scene of the
    same structure loads its programs instead of tracing and compiling them (seconds for a
    transient). The folder: `_cache_dir`."""
    path = _cache_dir()
    if path is None:
        return None
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None  # an unwritable cache is no error: the run just compiles
    import jax

    jax.config.update("jax_compilation_cache_dir", path)
    # every program, also the many small ones of building a model (sections, joints) that each
    # compile in well under a second but add up to seconds per process
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    from .io.programs import ProgramStore

    return ProgramStore(os.path.join(path, "programs"))


def main(argv=None) -> int:
    """Entry point of the ``beamjax`` console script; returns the exit status."""
    args = _parser().parse_args(argv)
    store = _compilation_cache()
    from ._config import program_store

    try:
        with program_store(store):
            return args.fn(args)
    except SceneError as e:
        print(f"beamjax {args.command}: invalid scene: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
