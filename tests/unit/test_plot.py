"""Plots: tip displacements (the paper's Fig. 2 layout) with units, round-off components and the
energy panel; mode shapes with rotations and named motions; sweep plots; 3-D animations. Every
kind is rendered and checked for content (not blank) and for its labels.

Synthetic results (no solve) except the mode naming, which solves one small modal cantilever."""

import struct
import tomllib

import matplotlib.image
import numpy as np
import pytest
from PIL import Image

import shared

import beamjax.cli as cli
from beamjax.api import solve
from beamjax.io.hdf5 import ResultsWriter, write_sweep
from beamjax.plot import (animate, deformed_figure, mode_motions, modes_figure, plot,
                          plot_modes, plot_sweep, plot_tip_displacements, sweep_figure,
                          tip_displacements_figure)
from beamjax.results import Results
from beamjax.scene import load_scene

SCENE = """title = "synthetic"

[[beams]]
name = "link1"
elements = 4

[[beams]]
name = "link2"
elements = 4
"""  # only what the plots read: the scene does not build (no sections, no points)

# a scene that builds: two links of the paper's 1 m box along x, SI units
BOX = """title = "two boxes"
units = "SI"

[materials.eglass]
kind = "lamina"
E1 = 53.78e9
E2 = 17.93e9
G12 = 8.96e9
nu12 = 0.25
density = 1968.9

[laminates.skin]
material = "eglass"
angles = [45, -45, -45, 45]
thickness = 0.025

[sections.box]
shape = "box"
width = 1.0
height = 1.0
laminate = "skin"

[[beams]]
name = "link1"
points = [[0, 0, 0], [10, 0, 0]]
elements = 4
section = "box"
e2 = [0, 1, 0]

[[beams]]
name = "link2"
points = [[10, 0, 0], [20, 0, 0]]
elements = 4
section = "box"
e2 = [0, 1, 0]

[analysis]
kind = "dynamic"
t_end = 2.0
dt = 0.04
"""


def dynamic_results(scene=SCENE):
    """Both links swing rigidly about y by φ(t) from 0 to π/2, u_y ~ 1e-10 m (round-off), with
    energies: kinetic, strain and potential whose sum is round-off."""
    t = np.linspace(0.0, 2.0, 51)
    X1 = np.stack([np.linspace(0, 10, 5), np.zeros(5), np.zeros(5)], 1)
    X2 = X1 + [10, 0, 0]
    phi = 0.5 * np.pi * np.sin(np.pi * t / 4) ** 2

    def swing(X):  # rigid rotation about y by phi(t), plus a round-off u_y
        c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
        return np.stack([c * X[:, 0], 1e-11 * np.sin(7 * t)[:, None] * X[:, 0], -s * X[:, 0]], -1)

    rotation = np.zeros((51, 5, 3))
    rotation[..., 1] = phi[:, None]
    K = 1e6 * np.sin(np.pi * t / 2) ** 2
    U = 1e4 * np.sin(3 * t) ** 2
    data = {"time": t, "beams/link1/X": X1, "beams/link2/X": X2,
            "beams/link1/x": swing(X1), "beams/link2/x": swing(X2),
            "beams/link1/rotation": rotation, "beams/link2/rotation": rotation,
            "energy/kinetic": K, "energy/strain": U, "energy/potential": -K - U + 1e-9}
    return Results(data=data, analysis="dynamic", scene=scene)


def modal_results():
    n = 10
    s = np.linspace(0, 1, 5)
    shapes = np.zeros((3, n, 6))
    for k in range(3):
        shapes[k, :5, 2] = np.sin((k + 1) * np.pi * s / 2)
        shapes[k, 5:, 1] = s ** (k + 1)
    X = np.stack([s, np.zeros(5), np.zeros(5)], 1)
    data = {"modal/frequencies": np.array([1.0, 2.5, 6.0]), "modal/shapes": shapes.reshape(3, -1),
            "beams/link1/X": X, "beams/link2/X": X + [1, 0, 0]}
    return Results(data=data, analysis="modal", scene=SCENE)


def assert_png(path, min_size=(300, 300)):
    raw = path.read_bytes()
    assert raw[:8] == b"\x89PNG\r\n\x1a\n" and raw[12:16] == b"IHDR"
    width, height = struct.unpack(">II", raw[16:24])
    assert width >= min_size[0] and height >= min_size[1]
    img = matplotlib.image.imread(path)
    assert img.shape[:2] == (height, width)
    assert np.std(img[..., :3]) > 0.05  # not blank: lines and text drawn


def legend_texts(ax):
    return [t.get_text() for t in ax.get_legend().get_texts()]


def write_results(res, path):
    with ResultsWriter(path, {k: v for k, v in res.data.items() if k.endswith("/X")},
                       {"analysis": res.analysis, "scene": res.scene}, xdmf=False) as w:
        w.extend({k: v for k, v in res.data.items() if not k.endswith("/X")})
        w.close("success")
    return path


# ------------------------------------------------------------------------------------------------
# tip displacements and energies
# ------------------------------------------------------------------------------------------------


def test_tip_displacements_png(tmp_path):
    out = tmp_path / "tips.png"
    assert plot_tip_displacements(dynamic_results(), out) == str(out)
    assert_png(out)
    one = tip_displacements_figure(dynamic_results(), beams=["link2"])
    assert legend_texts(one.axes[0]) == ["link2"] and len(one.axes[0].get_lines()) == 1
    with pytest.raises(ValueError, match="beams: 'link3' is not in these results; stored beams: "
                                         "link1, link2"):
        plot_tip_displacements(dynamic_results(), tmp_path / "x.png", beams=["link3"])


def test_tip_panels_have_units_a_marked_round_off_component_and_energies():
    fig = tip_displacements_figure(dynamic_results(BOX))
    ux, uy, uz, energy = fig.axes[:4]
    assert [ax.get_ylabel() for ax in (ux, uy, uz, energy)] == [
        "tip u_x (m)", "tip u_y (m)", "tip u_z (m)", "energy (J)"]
    assert energy.get_xlabel() == "time t (s)"
    assert fig.get_suptitle() == "two boxes: tip displacements and energies"
    assert legend_texts(ux) == ["link1", "link2"] and legend_texts(uz) == ["link1", "link2"]
    # u_y ≈ 1e-10 m next to swings of 20 m: drawn as zero lines, its size in the legend
    assert legend_texts(uy) == ["link1: round-off (max 1.0e-10 m), drawn as 0",
                                "link2: round-off (max 2.0e-10 m), drawn as 0"]
    assert all(np.all(line.get_ydata() == 0) for line in uy.get_lines())
    assert uy.get_ylim() == pytest.approx((-20.0, 20.0), rel=1e-6)  # the scale of the largest
    assert np.ptp(uz.get_lines()[1].get_ydata()) == pytest.approx(20.0, rel=1e-6)
    # the total energy is conserved to 1e-9 J of 1e6 J: round-off; the others are drawn
    texts = legend_texts(energy)
    assert texts[:3] == ["kinetic", "strain", "potential (gravity, dead loads)"]
    assert texts[3].startswith("total E: round-off (max ") and texts[3].endswith(" J), drawn as 0")
    # without units = "SI": scene units
    plain = tip_displacements_figure(dynamic_results())
    assert plain.axes[0].get_ylabel() == "tip u_x (scene units)"
    assert plain.axes[3].get_xlabel() == "time t (scene units)"
    # statics: three panels against the load factor, no energies
    data = dynamic_results().data
    static = Results(data={"time": data["time"][:3], "beams/link1/x": data["beams/link1/x"][:3],
                           "beams/link1/X": data["beams/link1/X"]}, analysis="static")
    fig = tip_displacements_figure(static)
    assert len(fig.axes) == 3 and fig.axes[-1].get_xlabel() == "load factor"


def test_plot_from_a_results_file_and_dispatch(tmp_path, capsys):
    h5 = write_results(dynamic_results(), tmp_path / "r.h5")
    out = tmp_path / "from_file.png"
    assert plot(h5, out) == str(out)
    assert_png(out)
    with pytest.raises(ValueError, match="a chosen output is plotted from sweep files only"):
        plot(h5, out, y="time")
    assert cli.main(["plot", str(h5), "-o", str(out), "--y", "time"]) == 2
    assert "beamjax plot: " in capsys.readouterr().err


# ------------------------------------------------------------------------------------------------
# mode shapes
# ------------------------------------------------------------------------------------------------


def test_mode_shapes_png_without_a_buildable_scene(tmp_path):
    out = tmp_path / "modes.png"
    assert plot(modal_results(), out) == str(out)  # modal results -> plot_modes
    assert_png(out)
    with pytest.raises(ValueError, match="not a modal analysis"):
        plot_modes(dynamic_results(), tmp_path / "x.png")
    with pytest.raises(ValueError, match="no stored steps to plot"):
        plot_tip_displacements(modal_results(), tmp_path / "x.png")
    with pytest.raises(ValueError, match=r"modes: 3 is not a mode of these results \(0 to 2\)"):
        modes_figure(modal_results(), modes=[3])
    # no sections: the modes are not named, frames from the node line (E2 = y, E3 = z), the
    # displacements and rotations compared among themselves
    left, right = modes_figure(modal_results(), modes=[0]).axes  # one mode: one row
    assert left.get_title(loc="left") == ("mode 1: motion not named (section mass and inertia "
                                          "unknown); f = 1 cycles per time unit (scene units)")
    assert legend_texts(left) == ["link1: u_1 axial: round-off, drawn as 0", "link1: u_2", "link1: u_3",
                                  "link2: u_1 axial: round-off, drawn as 0", "link2: u_2", "link2: u_3"]
    link1_u3, link2_u2 = left.get_lines()[2], left.get_lines()[4]
    np.testing.assert_allclose(link1_u3.get_ydata(), np.sin(np.pi * np.linspace(0, 1, 5) / 2))
    np.testing.assert_allclose(link2_u2.get_ydata(), np.linspace(0, 1, 5))
    assert left.get_xlabel() == "arc length s along the beam (scene units)"
    assert right.get_ylabel() == "θ_i / max|θ|" and right.get_title(loc="right") == (
        "max|θ| / max|u| = 0 rad per length unit (scene units)")


N_MODES = 7


@pytest.fixture(scope="module")
def cantilever():
    """The paper's box cantilever (examples/paper_box.toml) made modal: 10 elements, the height
    lowered to 0.6 m so that the two bending directions differ, no loads, 7 modes."""
    d = tomllib.loads((shared.EXAMPLES / "paper_box.toml").read_text())
    d["units"] = "SI"
    d["sections"]["box"]["height"] = 0.6
    d["beams"][0]["elements"] = 10
    del d["loads"]
    d["analysis"] = {"kind": "modal", "modes": N_MODES}
    scene = load_scene(d)
    return scene, solve(scene)


def closed_form_modes(scene):
    """(frequency Hz, motion) of the clamped-free beam, lowest first: Euler-Bernoulli bending
    f = (β_n L)² √(EI / m) / (2π L²) (EI2 bends along E3: "bending z"; EI3 along E2), Saint-Venant
    torsion f = (2n - 1) √(GJ / J_11) / (4 L), axial f = (2n - 1) √(EA / m) / (4 L)."""
    L = 10.0
    sec = scene.sections()["box"]
    eff = {k: float(v) for k, v in sec.effective().items()}
    m, J = sec.mass()
    m, J11 = float(m), float(J[0, 0])
    out = []
    for n, beta_L in enumerate((1.875104, 4.694091, 7.854757), start=1):
        out += [(beta_L ** 2 / (2 * np.pi * L ** 2) * np.sqrt(eff["EI2"] / m), "bending z"),
                (beta_L ** 2 / (2 * np.pi * L ** 2) * np.sqrt(eff["EI3"] / m), "bending y"),
                ((2 * n - 1) / (4 * L) * np.sqrt(eff["GJ"] / J11), "torsion"),
                ((2 * n - 1) / (4 * L) * np.sqrt(eff["EA"] / m), "axial")]
    return sorted(out)


def test_modes_are_named_by_their_dominant_motion_in_the_closed_form_order(cantilever, tmp_path):
    scene, res = cantilever
    closed = closed_form_modes(scene)
    f_ref = np.array([f for f, _ in closed])
    f = np.asarray(res["modal/frequencies"])
    print(f"\nmodes {f} Hz; closed form {[f'{x:.4g} {n}' for x, n in closed[:N_MODES]]}")
    np.testing.assert_allclose(f, f_ref[:N_MODES], rtol=0.1)  # shear and 10 elements
    # closed-form frequencies within 20 % of each other (here the first axial mode and the third
    # bending z one, 89.0 and 91.3 Hz) may come in either order: compare their names as a group
    assert f_ref[N_MODES] / f_ref[N_MODES - 1] > 1.2
    groups = np.cumsum(np.concatenate([[0], f_ref[1:N_MODES] / f_ref[:N_MODES - 1] > 1.2]))
    motions = mode_motions(res)
    names = [m for m, _ in motions]
    for g in range(groups[-1] + 1):
        at = np.flatnonzero(groups == g)
        assert sorted(names[i] for i in at) == sorted(closed[i][1] for i in at), (g, names)
    assert names[:5] == ["bending z", "bending y", "bending z", "bending y", "torsion"]
    assert sorted(names[5:]) == ["axial", "bending z"]
    for motion, shares in motions:
        assert shares[motion] > 0.99 and sum(shares.values()) == pytest.approx(1.0)

    fig = modes_figure(res)
    rows = np.reshape(fig.axes, (N_MODES, 2))
    for k, ((left, right), name) in enumerate(zip(rows, names)):
        title = left.get_title(loc="left")
        assert title.startswith(f"mode {k + 1}: {name} 100%; f = ") and title.endswith(" Hz")
        drawn = {"axial": ["u_1 axial"], "bending y": ["u_2", "θ_3"], "bending z": ["u_3", "θ_2"],
                 "torsion": ["θ_1 twist"]}[name]
        for ax in (left, right):  # the motion's own components drawn, the others round-off
            for text in legend_texts(ax):
                assert text.endswith(": round-off, drawn as 0") == (text not in drawn), (name, text)
    assert rows[0][0].get_xlabel() == "" and rows[-1][0].get_xlabel() == "arc length s along the beam (m)"
    out = tmp_path / "torsion.png"
    plot_modes(res, out, modes=[4])
    assert_png(out, (300, 150))


# ------------------------------------------------------------------------------------------------
# sweeps
# ------------------------------------------------------------------------------------------------

TINY = """title = "tiny"
units = "SI"

[sections.s]
shape = "matrix"
classical = { EA = 1e7, GA2 = 1e6, GA3 = 1e6, GJ = 1e4, EI2 = 2e4, EI3 = 3e4 }
mass = 1.0

[[beams]]
name = "b"
points = [[0, 0, 0], [2, 0, 0]]
elements = 4
section = "s"
"""


def write_tip_sweep(path):
    """A synthetic sweep of a 2 m cantilever: tip force P in (5, 10) (the vector [0, 0, P]) times
    EI2 in (1e4, 2e4, 4e4), outer product (EI2 fastest); tip deflection P L³ / 3EI; design 1 (P =
    5, EI2 = 2e4) did not converge."""
    P = np.repeat([5.0, 10.0], 3)
    EI = np.tile([1e4, 2e4, 4e4], 2)
    s = np.linspace(0.0, 2.0, 5)
    X = np.broadcast_to(np.stack([s, 0 * s, 0 * s], 1), (6, 5, 3))
    w = (P / EI)[:, None] * s ** 2 * (6.0 - s) / 6  # P s² (3L - s) / (6 EI)
    x = np.repeat(X[:, None], 2, axis=1).copy()
    x[:, 1, :, 2] = w
    rotation = np.zeros_like(x)
    rotation[:, 1, :, 1] = -(P / EI)[:, None] * s * (4.0 - s) / 2
    converged = np.ones((6, 2), bool)
    converged[1, 1] = False
    write_sweep(path, {"loads.0.value": np.stack([0 * P, 0 * P, P], 1), "sections.s.classical.EI2": EI},
                {"time": np.tile([0.0, 1.0], (6, 1)), "beams/b/X": X, "beams/b/x": x,
                 "beams/b/rotation": rotation, "solver/converged": converged},
                {"scene": TINY, "analysis": "static"})
    return path


def test_sweep_plot_draws_the_output_against_the_swept_values(tmp_path, capsys):
    path = write_tip_sweep(tmp_path / "sweep.h5")
    fig = sweep_figure(path)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "sections.s.classical.EI2 (N m^2)"
    assert ax.get_ylabel() == "tip displacement u at the last stored step (m)"
    assert fig.get_suptitle() == "tiny: sweep of 6 designs (1 not converged, not drawn)"
    texts = legend_texts(ax)
    assert texts[4:6] == ["b: u_z, loads.0.value[2] = 5", "b: u_z, loads.0.value[2] = 10"]
    assert texts[0] == "b: u_x, loads.0.value[2] = 5: round-off (max 0.0e+00 m), drawn as 0"
    lines = {t: line for t, line in zip(texts, ax.get_lines())}
    np.testing.assert_array_equal(lines["b: u_z, loads.0.value[2] = 5"].get_xdata(), [1e4, 4e4])
    np.testing.assert_allclose(lines["b: u_z, loads.0.value[2] = 10"].get_ydata(),
                               10 * 8 / (3 * np.array([1e4, 2e4, 4e4])))
    # a chosen output: the tip rotation about y
    ax = sweep_figure(path, y="beams/b/rotation[-1,-1,1]").axes[0]
    assert ax.get_ylabel() == "rotation vector: beams/b/rotation[-1,-1,1] (rad)"
    np.testing.assert_allclose(ax.get_lines()[1].get_ydata(), -10 * 4 / (2 * np.array([1e4, 2e4, 4e4])))
    out = tmp_path / "sweep.png"
    assert cli.main(["plot", str(path), "-o", str(out), "--y", "beams/b/rotation[-1,-1,1]"]) == 0
    assert capsys.readouterr().out == f"{out}\n"
    assert_png(out)
    # clear errors, exit status 2
    with pytest.raises(ValueError, match=r"y 'beams/b/rotation\[-1\]': beams/b/rotation\[-1\] is an "
                                         r"array of shape \(5, 3\) per design; index it down"):
        plot_sweep(path, out, y="beams/b/rotation[-1]")
    with pytest.raises(ValueError, match=r"index \[5\] is out of range"):
        plot_sweep(path, out, y="time[5]")
    assert cli.main(["plot", str(path), "-o", str(out), "--y", "energy/kinetic"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"beamjax plot: {path}: y 'energy/kinetic': 'energy/kinetic' is not a dataset "
                          "of this sweep; datasets: beams/b/X, beams/b/rotation, beams/b/x, solver/converged")


def test_modal_sweep_plots_every_frequency_against_ply_angles(tmp_path):
    angles = np.repeat(np.linspace(0.0, 90.0, 4)[:, None], 4, axis=1)  # start:stop:num on all plies
    f = np.stack([10 + angles[:, 0] / 10, 30 + angles[:, 0] / 5], 1)
    write_sweep(tmp_path / "modal.h5", {"laminates.skin.angles": angles}, {"modal/frequencies": f},
                {"scene": 'title = "plies"', "analysis": "modal"})
    ax = sweep_figure(tmp_path / "modal.h5").axes[0]
    assert ax.get_xlabel() == "laminates.skin.angles (deg)"  # degrees in any unit system
    assert ax.get_ylabel() == "natural frequency f (scene units)"
    assert legend_texts(ax) == ["mode 1", "mode 2"]
    np.testing.assert_array_equal(ax.get_lines()[1].get_ydata(), f[:, 1])


# ------------------------------------------------------------------------------------------------
# 3-D views and animations
# ------------------------------------------------------------------------------------------------


def test_animation_gif_and_the_3d_view_of_the_sections(tmp_path, capsys):
    res = dynamic_results(BOX)
    h5 = write_results(res, tmp_path / "r.h5")
    gif = tmp_path / "r.gif"
    assert cli.main(["animate", str(h5), "-o", str(gif), "--frames", "4"]) == 0
    assert capsys.readouterr().out == f"{gif}\n"
    with Image.open(gif) as im:
        assert im.n_frames == 4
        frames = []
        for i in range(4):
            im.seek(i)
            frames.append(np.asarray(im.convert("L"), float))
    assert min(np.std(fr) for fr in frames) > 10  # not blank
    assert np.mean(np.abs(frames[0] - frames[-1])) > 1  # the beams swing

    fig = deformed_figure(res)  # the last step: both links hang down along -z
    ax = fig.axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()) == ("x (m)", "y (m)", "z (m)")
    assert fig.get_suptitle() == "two boxes: deformed beams, t = 2 s"
    axis = next(line for line in ax.get_lines() if line.get_gid() == "link2:axis")
    np.testing.assert_allclose(axis.get_data_3d()[2], -np.linspace(10, 20, 5), atol=1e-12)
    rings = [line for line in ax.get_lines() if line.get_gid() == "link2:section"]
    assert len(rings) == 5  # the box's midline at every node, turned with the node: horizontal,
    for ring in rings:  # E3 now along x, E2 still along y
        x, y, z = ring.get_data_3d()
        assert len(x) == 5 and np.ptp(z) < 1e-9
        assert np.ptp(x) == pytest.approx(1.0) and np.ptp(y) == pytest.approx(1.0)
    assert len([line for line in ax.get_lines() if line.get_gid() == "link1:along"]) == 4  # corners
    # no section outline without a buildable scene; errors
    assert deformed_figure(dynamic_results()).axes[0].get_legend().get_title().get_text().startswith(
        "no section outline")
    assert cli.main(["animate", str(h5), "-o", str(tmp_path / "r.avi")]) == 2
    assert "the animation is written as .gif or .mp4, not '.avi'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="no stored steps to draw"):
        animate(modal_results(), tmp_path / "m.gif")
