"""The beamjax command line: run / check / info, exit codes, and the section summary."""

import io
import re
import shutil
import time
import tomllib

import numpy as np
import pytest

import shared

import beamjax.cli as cli
from beamjax.io.hdf5 import read_results
from beamjax.results import Results
from beamjax.scene import SceneError, load_scene

EXAMPLE = shared.EXAMPLES / "paper_box.toml"


def printed_matrix(text: str) -> np.ndarray:
    """The 9x9 𝔻 printed by `section_summary` (rows start with a strain name)."""
    rows = []
    for name in cli.STRAIN_NAMES:
        m = re.search(rf"^\s+{name}((?:\s+-?\d\.\d{{4}}e[+-]\d\d){{9}})$", text, re.M)
        rows.append([float(x) for x in m.group(1).split()])
    return np.array(rows)


def test_check(capsys):
    assert cli.main(["check", str(EXAMPLE)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("OK\nscene: paper box section: 10 m E-glass/epoxy cantilever\n")
    assert "beams: cantilever (16 elements, section box)" in out
    assert "analysis: static (steps = 5)" in out


def test_invalid_scene_exits_2_with_the_key_path(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(EXAMPLE.read_text().replace('torsion = "flow"', 'torsion = "flo"'))
    for command in ("check", "run"):
        assert cli.main([command, str(bad)]) == 2
        captured = capsys.readouterr()
        assert captured.out == ""
        assert captured.err == (f'beamjax {command}: invalid scene: sections.box.torsion: "flo" '
                                'is not valid; choose one of "flow", "warping", "paper"\n')
    assert cli.main(["check", str(tmp_path / "none.toml")]) == 2
    assert "no such scene file" in capsys.readouterr().err


def test_run_and_info_on_the_example(tmp_path, capsys):
    out_file = tmp_path / "paper_box.h5"
    png = tmp_path / "paper_box.png"
    assert cli.main(["run", str(EXAMPLE), "-o", str(out_file), "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    D = printed_matrix(out)
    # docs/formulation.md §9, candidate A box: D_00 = 9.9903e9, D_11 = D_22 = 1.6700e9,
    # flow theory D_33 = D_44 = 3.2040e9, D_55 = 1.6234e9, D_56 = D_57 = -1.1442e6, D_66 = 9.4890e7
    assert D[0, 0] == 9.9903e9
    assert D[1, 1] == D[2, 2] == 1.6700e9 and D[3, 3] == D[4, 4] == 3.2040e9
    assert D[5, 5] == 1.6234e9 and D[5, 6] == D[5, 7] == -1.1442e6 and D[6, 6] == 9.4890e7
    assert D[0, 6] == D[0, 7] == 8.3252e8
    assert np.count_nonzero(D[:6, :6] - np.diag(np.diag(D[:6, :6]))) == 0  # round-off shown as 0
    assert "mass m = 7.8756e+02 per unit length" in out
    assert "EA = 9.9903e+09" in out and "GJ = 1.6234e+09" in out
    assert "none: the linear 6x6 block is diagonal" in out
    assert "solve: success: converged in 5 load steps" in out
    tip = re.search(r"cantilever: u = \[(.*?)\]", out).group(1)
    u = np.array([float(x) for x in tip.split(",")])
    np.testing.assert_allclose(u[2], 2.0253e-2, rtol=1e-4)  # see test_results.py for the reference
    assert f"results: {out_file}" in out and f"plot: {png}" in out
    assert out_file.exists() and out_file.with_suffix(".xmf").exists()
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000

    assert cli.main(["info", str(out_file)]) == 0
    info = capsys.readouterr().out
    assert "status: success" in info and "analysis: static" in info
    assert "/beams/cantilever/x  (6, 17, 3)  float64" in info
    assert "/solver/iterations  (6,)  int32" in info
    assert "scene: <TOML, " in info
    assert cli.main(["info", "--scene", str(out_file)]) == 0
    text = capsys.readouterr().out.split("/time  (6,)  float64\n  scene:\n", 1)[1]
    again = load_scene(tomllib.loads(text))
    assert again.structure == load_scene(EXAMPLE).structure

    replot = tmp_path / "again.png"
    assert cli.main(["plot", str(out_file), "-o", str(replot)]) == 0
    assert capsys.readouterr().out == f"{replot}\n"
    assert replot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_solver_failure_exits_1_and_keeps_the_file(tmp_path, capsys, monkeypatch):
    """A non-finite tip force (which a scene file cannot hold) makes load step 1 fail."""
    failing = load_scene(EXAMPLE).set("loads.0.value", np.array([0.0, 0.0, np.nan]))
    monkeypatch.setattr(cli, "load_scene", lambda path: failing)
    out_file = tmp_path / "failed.h5"
    assert cli.main(["run", str(EXAMPLE), "-o", str(out_file)]) == 1
    captured = capsys.readouterr()
    assert captured.err.startswith("compiling the static solver programs")  # the progress line
    assert captured.err.splitlines()[1].startswith("beamjax run: solver failure: load step 1 of 5 failed")
    assert "residual history" in captured.err and str(out_file) in captured.err
    assert "solve: failed" in captured.out and "Traceback" not in captured.err
    back = read_results(out_file)
    assert back.status == "failed" and back.n_steps == 1  # the reference state
    np.testing.assert_array_equal(back["time"], [0.0])


def test_unreadable_or_unwritable_files_exit_2(tmp_path, capsys):
    assert cli.main(["info", str(tmp_path / "none.h5")]) == 2
    assert "cannot read an HDF5 results file" in capsys.readouterr().err
    assert cli.main(["plot", str(tmp_path / "none.h5"), "-o", str(tmp_path / "p.png")]) == 2
    assert "beamjax plot: " in capsys.readouterr().err
    assert cli.main(["run", str(EXAMPLE), "--plot", str(tmp_path / "no" / "r.png")]) == 2
    assert "its folder does not exist" in capsys.readouterr().err
    assert cli.main(["run", str(EXAMPLE), "-o", str(tmp_path / "no" / "r.h5")]) == 2
    captured = capsys.readouterr()
    assert "its folder does not exist" in captured.err and captured.out == ""


def test_coupling_summary_of_CAS_and_CUS_boxes():
    """docs/formulation.md §9, E-glass set B, [30]_4 walls, flow theory: the printed couplings."""
    mat = {"kind": "lamina", "E1": 38.6e9, "E2": 8.27e9, "G12": 4.14e9, "G13": 4.14e9,
           "G23": 3.0e9, "nu12": 0.26, "density": 1800.0}
    scene = load_scene({
        "materials": {"b": mat},
        "laminates": {"p30": {"material": "b", "angles": [30] * 4, "thickness": 0.025},
                      "m30": {"material": "b", "angles": [-30] * 4, "thickness": 0.025}},
        "sections": {
            "cas": {"shape": "box", "width": 1.0, "height": 1.0,
                    "walls": {"top": "p30", "left": "p30", "bottom": "m30", "right": "m30"}},
            "cus": {"shape": "box", "width": 1.0, "height": 1.0, "laminate": "p30"}},
        "beams": [{"name": "x", "points": [[0, 0, 0], [1, 0, 0]], "elements": 1,
                   "section": "cas"}],
    })
    secs = scene.sections()
    cas = cli.section_summary("cas", scene.structure["sections"]["cas"], secs["cas"])
    cus = cli.section_summary("cus", scene.structure["sections"]["cus"], secs["cus"])

    def entry(text, words, ij):
        line = next(l for l in text.splitlines() if l.strip().startswith(words + ":"))
        return float(re.search(rf"𝔻_{ij} = (\S+)", line).group(1))

    assert entry(cas, "bending–twist", "15") == -3.5823e8
    assert entry(cas, "bending–twist", "25") == 3.5823e8
    assert entry(cas, "extension–shear", "03") == entry(cas, "extension–shear", "04") == 1.4202e9
    assert entry(cas, "bending–bending (product of inertia)", "12") == -1.6067e8
    assert "extension–twist" not in cas
    assert entry(cus, "extension–twist", "05") == -1.4202e9
    assert entry(cus, "bending–shear", "13") == 7.1010e8
    assert entry(cus, "bending–shear", "24") == -7.1010e8
    assert "bending–twist" not in cus and "extension–shear" not in cus
    # coupling coefficient c = D_05 / sqrt(D_00 D_55) = -1.4202e9 / sqrt(8.7346e9 * 7.9678e8)
    c = float(re.search(r"𝔻_05 = \S+ \(c = (\S+)\)", cus).group(1))
    np.testing.assert_allclose(c, -1.4202e9 / np.sqrt(8.7346e9 * 7.9678e8), rtol=1e-3)
    # the words logic on a synthetic matrix: only the entries set are reported
    D = np.eye(9)
    D[3, 5] = D[5, 3] = 0.25
    assert cli.coupling_lines(D) == [
        "    shear–twist (shear centre off the pole): 𝔻_35 = 2.5000e-01 (c = +0.25)"]


def test_dynamic_and_modal_summaries():
    """The summaries' numbers from synthetic results: 4 stored steps of every 5 time steps, a
    free-falling tip (x = X + ½ g t²), energies that lose 2 J of a largest kinetic energy of 400 J."""
    t = np.array([0.0, 0.05, 0.1, 0.15])
    X = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    x = X[None] + np.stack([np.zeros_like(t), np.zeros_like(t), -0.5 * 9.81 * t**2], 1)[:, None]
    kinetic = np.array([0.0, 100.0, 400.0, 300.0])
    potential = np.array([0.0, -100.0, -400.0, -302.0])
    data = {"time": t, "beams/b/X": X, "beams/b/x": x, "beams/b/rotation": np.zeros_like(x),
            "energy/kinetic": kinetic, "energy/strain": np.zeros(4), "energy/potential": potential,
            "solver/iterations": np.array([0, 10, 12, 15], np.int32),
            "solver/residual": np.array([0.0, 1e-10, 3e-10, 2e-10]),
            "joints/0/force": np.array([[0.0, 0, -1.0]] * 4)}
    r = Results(data=data, analysis="dynamic", message="integrated", compile_seconds=2.5,
                run_seconds=0.5, scene='[[joints]]\nkind = "spherical"\n\n[output]\nevery = 5\n')
    text = cli.solve_summary(r)
    assert "time steps: 15 (t = 0 to 0.15), stored: 4 (every 5)" in text
    assert "Newton iterations per time step: 2.47 on average, 2.00 to 3.00" in text  # 37 / 15
    assert "at most 3.000e-10, last 2.000e-10" in text
    assert "b: x = [1.0000e+00, 0.0000e+00, -1.1036e-01]" in text  # ½ 9.81 0.15²
    assert ("initial 0.0000e+00, final -2.0000e+00; E_final - E_initial = -2.0000e+00 = -0.500 % "
            "of the largest kinetic energy 4.0000e+02") in text
    assert "joint 0 (spherical): kλ = [0.0000e+00, 0.0000e+00, -1.0000e+00]" in text
    assert "time: compile 2.50 s, run 0.50 s" in text
    modal = Results(data={"modal/frequencies": np.array([2.0, 8.0]), "beams/b/X": X},
                    analysis="modal", message="2 modes")
    text = cli.solve_summary(modal)
    assert "modal analysis, 2 modes" in text and "     1               2          0.5" in text
    assert "     2               8        0.125" in text


# ----------------------------------------------------------------------------------------------
# sweep and optimize
# ----------------------------------------------------------------------------------------------

TINY = """
[sections.s]
shape = "matrix"
classical = { EA = 1e7, GA2 = 1e6, GA3 = 1e6, GJ = 1e4, EI2 = 2e4, EI3 = 3e4 }
mass = 1.0
inertia = [[2e-3, 0, 0], [0, 1e-3, 0], [0, 0, 1e-3]]

[[beams]]
name = "b"
points = [[0, 0, 0], [2, 0, 0]]
elements = 4
section = "s"

[[supports]]
at = "b:start"
fix = "all"

[[loads]]
kind = "force"
at = "b:end"
value = [0.0, 0.0, 10.0]

[analysis]
kind = "static"
steps = 1
"""


def test_sweep_command_writes_the_swept_values_as_coordinates(tmp_path, capsys):
    import h5py

    scene = tmp_path / "tiny.toml"
    scene.write_text(TINY)
    out = tmp_path / "sweep.h5"
    code = cli.main(["sweep", str(scene), "--set", "loads.0.value=[[0,0,5],[0,0,10],[0,0,20]]",
                     "--set", "sections.s.classical.EI2=1e4:4e4:2", "-o", str(out)])
    assert code == 0, capsys.readouterr()
    assert "swept 6 designs" in capsys.readouterr().out
    with h5py.File(out) as f:
        P = f["sweep/loads.0.value"][:, 2]
        EI = f["sweep/sections.s.classical.EI2"][:]
        w = f["beams/b/x"][:, -1, -1, 2]
        assert f.attrs["n_designs"] == 6 and f["solver/converged"][:].all()
    np.testing.assert_array_equal(P, [5, 5, 10, 10, 20, 20])
    np.testing.assert_array_equal(EI, [1e4, 4e4] * 3)
    # the discrete cantilever of 4 one-point elements: PL^3/3EI (1 - 1/4N^2) + PL/GA
    np.testing.assert_allclose(w, P * 8 / (3 * EI) * (1 - 1 / 64) + P * 2 / 1e6, rtol=5e-5)
    assert cli.main(["sweep", str(scene), "--set", "loads.0.nope=1:2:3"]) == 2


def test_sweep_over_two_processes_with_jax_distributed(tmp_path):
    """A multi-host sweep on one machine: two processes of ``beamjax sweep`` joined by
    ``jax.distributed`` (BEAMJAX_COORDINATOR / NUM_PROCESSES / PROCESS_ID, one CPU device each,
    gloo collectives), 7 designs padded to 8 and split 4 + 4; process 0 writes the file, and every
    design equals the discrete closed form of the one-point-integrated cantilever."""
    import os
    import socket
    import subprocess
    import sys

    import h5py

    scene = tmp_path / "tiny.toml"
    scene.write_text(TINY)
    out = tmp_path / "sweep.h5"
    with socket.socket() as sock:  # a free port for the coordinator
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    env = dict(os.environ, BEAMJAX_COORDINATOR=f"127.0.0.1:{port}", BEAMJAX_NUM_PROCESSES="2",
               BEAMJAX_CACHE_DIR="off")
    # one CPU device per process (drop any forced device count; keep conftest's faster compiles)
    env["XLA_FLAGS"] = " ".join(f for f in env.get("XLA_FLAGS", "").split()
                                if not f.startswith("--xla_force_host_platform_device_count"))
    cmd = [sys.executable, "-m", "beamjax.cli", "sweep", str(scene), "--set", "loads.0.value=[" +
           ",".join(f"[0,0,{p}]" for p in range(5, 40, 5)) + "]", "-o", str(out)]
    procs = [subprocess.Popen(cmd, env=dict(env, BEAMJAX_PROCESS_ID=str(i)), stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True) for i in range(2)]
    logs = [p.communicate(timeout=300)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs), "\n".join(logs)
    assert all("swept 7 designs" in log and "on 2 device(s)" in log for log in logs), logs
    assert "results:" in logs[0] and "results:" not in logs[1]
    with h5py.File(out) as f:
        P = f["sweep/loads.0.value"][:, 2]
        w = f["beams/b/x"][:, -1, -1, 2]
        assert f["solver/converged"][:].all()
    np.testing.assert_array_equal(P, np.arange(5, 40, 5))
    np.testing.assert_allclose(w, P * 8 / (3 * 2e4) * (1 - 1 / 64) + P * 2 / 1e6, rtol=5e-5)


def test_optimize_command_finds_the_bound_and_writes_the_scene(tmp_path, capsys):
    """Minimise the tip deflection over the bending stiffness EI2, boxed in [1e4, 5e4]: the optimum
    is the upper bound (the projection holds it there)."""
    scene = tmp_path / "tiny.toml"
    scene.write_text(TINY)
    out = tmp_path / "opt.toml"
    code = cli.main(["optimize", str(scene), "--objective", "minimize beams/b/x[-1,-1,2]",
                     "--vary", "sections.s.classical.EI2=1e4:5e4", "-o", str(out), "--max-steps", "30"])
    printed = capsys.readouterr()
    assert code == 0, printed
    assert float(load_scene(out).get("sections.s.classical.EI2")) == 5e4
    assert "optimised scene" in printed.out


def test_optimize_command_with_a_constraint_stops_on_it(tmp_path, capsys):
    """Maximise the tip deflection over EI2 in [1e4, 5e4] subject to deflection <= 1e-3: the optimum
    is the stiffness at which the constraint is active, from the discrete closed form of the
    one-point element, w = P L³ / (3 EI) (1 − 1/4N²) + P L / GA (P = 10, L = 2, N = 4)."""
    scene = tmp_path / "tiny.toml"
    scene.write_text(TINY)
    out = tmp_path / "opt.toml"
    code = cli.main(["optimize", str(scene), "--objective", "maximize beams/b/x[-1,-1,2]",
                     "--vary", "sections.s.classical.EI2=1e4:5e4",
                     "--constraint", "beams/b/x[-1,-1,2] <= 1e-3",
                     "-o", str(out)])
    printed = capsys.readouterr()
    assert code == 0, printed
    assert "beams/b/x[-1,-1,2] <= 1e-3: g = " in printed.out and "(active)" in printed.out
    EI = 10 * 8 / 3 * (1 - 1 / 64) / (1e-3 - 10 * 2 / 1e6)
    assert float(load_scene(out).get("sections.s.classical.EI2")) == pytest.approx(EI, rel=1e-5)


def test_optimize_command_rejects_bad_options_before_compiling(tmp_path, capsys):
    scene = tmp_path / "tiny.toml"
    scene.write_text(TINY)
    for extra, words in ((["--starts", "0"], "--starts 0: need an integer >= 1"),
                         (["--constraint", "beams/b/x[0] < 1"], "--constraint")):
        code = cli.main(["optimize", str(scene), "--objective", "minimize beams/b/x[-1,-1,2]",
                         "--vary", "sections.s.classical.EI2=1e4:5e4", *extra])
        assert code == 2 and words in capsys.readouterr().err


def test_parse_constraint_reads_both_sides_and_modal_datasets():
    from beamjax.scene import SceneError

    c = cli.parse_constraint("max(beams/b/failure/tsai_wu[-1]) <= 0.8")
    assert c.upper == 0.8 and c.lower is None and c.analysis is None
    assert float(c.fn({"beams/b/failure/tsai_wu": np.array([[0.1, 0.3], [0.2, 0.7]])})) == 0.7
    c = cli.parse_constraint("modal/frequencies[2] >= 5")
    assert c.lower == 5.0 and c.analysis == {"kind": "modal", "modes": 3}
    for bad in ("beams/b/x[0] < 1", "max(beams/b/x[0] <= 1", "beams/b/x[0] <= one"):
        with pytest.raises(SceneError, match="constraint"):
            cli.parse_constraint(bad)


def test_parse_objective_rejects_bad_text():
    import pytest

    from beamjax.scene import SceneError

    for bad in ("beams/b/x[0]", "minimize", "maximize abs(beams/b/x[0]"):
        with pytest.raises(SceneError, match="objective"):
            cli.parse_objective(bad)
    obj = cli.parse_objective("maximize abs(beams/b/x[-1,-1,2])")
    assert float(obj({"beams/b/x": np.array([[[0.0, 0.0, -3.0]]])})) == -3.0


def test_sweep_shards_over_one_cpu_device_per_core(tmp_path, monkeypatch):
    """``beamjax sweep`` in a fresh process splits the host CPU into one XLA device per core it
    may use (XLA:CPU runs one batched program on about one thread); ``--devices N`` asks for N,
    unless XLA_FLAGS sets a count or JAX has started (then nothing changes)."""
    import os
    import subprocess
    import sys

    from jax._src import xla_bridge

    scene = tmp_path / "tiny.toml"
    scene.write_text(TINY)
    env = dict(os.environ, BEAMJAX_CACHE_DIR="off")
    env["XLA_FLAGS"] = " ".join(f for f in env.get("XLA_FLAGS", "").split()
                                if not f.startswith("--xla_force_host_platform_device_count"))
    cores = len(os.sched_getaffinity(0))
    cmd = [sys.executable, "-m", "beamjax.cli", "sweep", str(scene), "--set",
           "loads.0.value=[[0,0,5],[0,0,10]]"]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert f"swept 2 designs (loads.0.value) on {cores} device(s)" in out.stdout, out.stdout
    # the flag itself, in this process (whose backend has started: pretend it has not)
    monkeypatch.setattr(xla_bridge, "backends_are_initialized", lambda: False)
    monkeypatch.setenv("XLA_FLAGS", "--xla_backend_optimization_level=0")
    cli._cpu_devices(3)
    assert os.environ["XLA_FLAGS"] == ("--xla_backend_optimization_level=0 "
                                       "--xla_force_host_platform_device_count=3")
    cli._cpu_devices(5)  # a count is set: left as it is
    assert os.environ["XLA_FLAGS"].endswith("device_count=3")
    monkeypatch.setenv("XLA_FLAGS", "")
    monkeypatch.setenv("BEAMJAX_COORDINATOR", "127.0.0.1:1")  # multi-process: one device each
    cli._cpu_devices(None)
    assert os.environ["XLA_FLAGS"] == ""
    with pytest.raises(SceneError, match="--devices = 0"):
        cli._cpu_devices(0)


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_line_redraws_every_second_on_a_terminal_and_throttles_plain_lines():
    """On a terminal the line is redrawn in place (``\\r``) by the ticker at least once a second,
    also while no event comes (a long chunk); elsewhere one plain line per phase, then at most one
    per PLAIN_EVERY seconds, and the last state at the end."""
    from beamjax.api import Progress

    tty = _Terminal()
    with cli._ProgressLine(stream=tty, cache="/c") as line:
        line(Progress("dynamic", "compiling", total=1000, t_end=2.0))
        line(Progress("dynamic", "running", done=200, total=1000, t=0.4, t_end=2.0, iterations=400,
                      steps=200, elapsed=1.0))
        time.sleep(2.3)  # a long chunk: no event
    text = tty.getvalue()
    assert text.count("\r") >= 4 and text.endswith("\n")  # 2 events + >= 2 ticks
    assert "compiling the dynamic solver programs (0 s)" in text
    width = shutil.get_terminal_size().columns
    assert all(len(part.rstrip()) < width for part in text.split("\r"))  # never wraps
    last = text.rstrip().split("\r")[-1]
    assert re.match(r"t = 0.4/2 s \[ 20 %\] step 200/1000, \S+ steps/s, 2.00 Newton it./step, ETA \d+ s$",
                    last.rstrip()), last

    plain = io.StringIO()
    with cli._ProgressLine(stream=plain, cache="/c") as line:
        line(Progress("static", "compiling", total=10))
        for k in range(1, 11):
            line(Progress("static", "running", done=k, total=10, t=k / 10, iterations=3 * k, steps=k))
    lines = plain.getvalue().splitlines()
    assert len(lines) == 3 and "\r" not in plain.getvalue()
    assert lines[0] == ("compiling the static solver programs; a later run of this scene structure loads "
                        "them from /c")
    assert lines[1].startswith("load 0.1 [ 10 %] step 1/10, ")
    assert lines[2].startswith("load 1 [100 %] step 10/10, ")
    assert "3.00 Newton it./step" in lines[2]
    quiet = io.StringIO()
    with cli._ProgressLine(stream=quiet, quiet=True) as line:
        line(Progress("static", "compiling", total=10))
    assert quiet.getvalue() == ""


def test_modal_summary_names_rigid_body_modes():
    """A mechanism's rigid-body modes (0 Hz from the shifted eigen-solve) are named, not given an
    infinite period."""
    r = Results(data={"modal/frequencies": np.array([0.0, 0.0, 2.03, 12.54])}, analysis="modal",
                message="4 modes", compile_seconds=1.0, run_seconds=0.1, scene="")
    lines = cli.modal_summary(r).splitlines()
    assert lines[0] == "solve: success: modal analysis, 4 modes"
    assert [("rigid-body mode (0 Hz)" in line) for line in lines[2:6]] == [True, True, False, False]
    assert lines[4].split() == ["3", "2.03", "0.4926"]
