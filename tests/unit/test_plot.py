"""Plots: tip displacements (the paper's Fig. 2 layout) and mode shapes write valid PNG files.

Synthetic results (no solve): fast."""

import struct

import matplotlib.image
import numpy as np
import pytest

from beamjax.io.hdf5 import ResultsWriter
from beamjax.plot import plot, plot_modes, plot_tip_displacements
from beamjax.results import Results

SCENE = """title = "synthetic"

[[beams]]
name = "link1"
elements = 4

[[beams]]
name = "link2"
elements = 4
"""  # only what the plots read (a results file stores the full scene)


def dynamic_results():
    t = np.linspace(0.0, 2.0, 51)
    X1 = np.stack([np.linspace(0, 10, 5), np.zeros(5), np.zeros(5)], 1)
    X2 = X1 + [10, 0, 0]
    phi = 0.5 * np.pi * np.sin(np.pi * t / 4) ** 2

    def swing(X):  # rigid rotation about y by phi(t)
        c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
        return np.stack([c * X[:, 0], np.zeros_like(c * X[:, 0]), -s * X[:, 0]], -1)

    data = {"time": t, "beams/link1/X": X1, "beams/link2/X": X2,
            "beams/link1/x": swing(X1), "beams/link2/x": swing(X2)}
    return Results(data=data, analysis="dynamic", scene=SCENE)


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


def test_tip_displacements_png(tmp_path):
    out = tmp_path / "tips.png"
    assert plot_tip_displacements(dynamic_results(), out) == str(out)
    assert_png(out)
    one = tmp_path / "one.png"
    plot_tip_displacements(dynamic_results(), one, beams=["link2"])
    assert_png(one)
    with pytest.raises(ValueError, match="beams: 'link3' is not in these results; stored beams: "
                                         "link1, link2"):
        plot_tip_displacements(dynamic_results(), tmp_path / "x.png", beams=["link3"])


def test_plot_from_a_results_file_and_dispatch(tmp_path):
    res = dynamic_results()
    h5 = tmp_path / "r.h5"
    with ResultsWriter(h5, {k: v for k, v in res.data.items() if k.endswith("/X")},
                       {"analysis": "dynamic", "scene": SCENE}, xdmf=False) as w:
        w.extend({k: v for k, v in res.data.items() if not k.endswith("/X")})
        w.close("success")
    out = tmp_path / "from_file.png"
    assert plot(h5, out) == str(out)
    assert_png(out)


def test_mode_shapes_png(tmp_path):
    out = tmp_path / "modes.png"
    assert plot(modal_results(), out) == str(out)  # modal results -> plot_modes
    assert_png(out)
    plot_modes(modal_results(), tmp_path / "first.png", modes=[0])
    assert_png(tmp_path / "first.png", (300, 150))
    with pytest.raises(ValueError, match="not a modal analysis"):
        plot_modes(dynamic_results(), tmp_path / "x.png")
    with pytest.raises(ValueError, match="no stored steps to plot"):
        plot_tip_displacements(modal_results(), tmp_path / "x.png")
