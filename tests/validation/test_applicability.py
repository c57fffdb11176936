"""Warnings where a model leaves its range of accuracy, checked against the errors they estimate.

* Thin walls: the thin-walled bending stiffness of an isotropic square box against the solid
  walls' closed form ((b + e)⁴ − (b − e)⁴)/12, the relative difference −(3/4) r²/(1 + r²) that
  `beamjax.sections.THIN_WALL_LIMIT` documents (r = e/b), and the warning of a scene beyond it.
* Elements turned too far: a steel cantilever rolled into a full circle by a tip moment 2πEI/L
  (exact: the tip returns to the clamp). With 16 elements each turns by about 23°; the warning's
  α²/6 estimate is checked against the true tip error, and the warning is stored in the results
  file. With 4 elements the solve stops near load factor 0.63 however many load steps it gets; its
  message says so and names an element count, which then carries the full load.
* A time step too long for the first bending mode: the period estimate against the modal solve of
  the clamped link, and the warning of a pendulum at dt = 0.1 s (none at 1 ms).
"""

import math
import re

import numpy as np
import pytest

import beamjax
from beamjax import materials, sections
from beamjax.io.hdf5 import read_results
from beamjax.laminate import Laminate
from beamjax.model import TURN_WARNING

E, NU = 2.1e11, 0.3
B, H, L = 0.01, 0.004, 1.0
EI = E * B * H**3 / 12


@pytest.mark.parametrize("ratio", [0.05, 0.15, 0.3])
def test_thin_walled_box_bending_stiffness_against_solid_walls(ratio):
    steel = materials.Isotropic(E=E, nu=NU, density=7850.0)
    b, e = 1.0, ratio
    box = sections.box(b, b, Laminate((steel,), [0.0], [e]))
    exact = E * ((b + e) ** 4 - (b - e) ** 4) / 12
    rel = float(box.stiffness()[1, 1]) / exact - 1
    documented = -(0.75 * ratio**2) / (1 + ratio**2)
    assert abs(rel / documented - 1) < 0.05, (rel, documented)  # the rest: Poisson in N_ss = 0
    assert sections.thickness_ratio(box) == pytest.approx((ratio, e, b), rel=1e-12)


def _box_scene(e):
    return {"materials": {"steel": {"kind": "isotropic", "E": E, "nu": NU, "density": 7850.0}},
            "laminates": {"wall": {"material": "steel", "angles": [0.0], "thickness": e}},
            "sections": {"box": {"shape": "box", "width": 0.5, "height": 0.4, "laminate": "wall"}},
            "beams": [{"name": "b", "points": [[0, 0, 0], [5, 0, 0]], "elements": 2, "section": "box"}],
            "supports": [{"at": "b:start", "fix": "all"}],
            "analysis": {"kind": "modal", "modes": 2}}


def test_walls_too_thick_for_thin_walled_theory_are_warned_about():
    assert beamjax.load_scene(_box_scene(0.04)).warnings() == []  # e/b = 0.1
    (line,) = beamjax.load_scene(_box_scene(0.12)).warnings()  # e/b = 0.3 on the 0.4 m side
    assert line == ("sections.box: walls 0.12 thick on a midline 0.4 across (e/b = 0.3) are beyond "
                    "thin-walled theory (e/b <= 0.15): its stiffnesses are then off by more than about "
                    "2 % (the bending stiffness of a square box by 6.2%)")
    results = beamjax.solve(beamjax.load_scene(_box_scene(0.12)))
    assert results.warnings == (line,)


def _rollup(n, steps=40):
    return {"materials": {"steel": {"kind": "isotropic", "E": E, "nu": NU, "density": 7850.0}},
            "sections": {"s": {"shape": "rectangle", "width": B, "height": H, "material": "steel"}},
            "beams": [{"name": "b", "points": [[0, 0, 0], [L, 0, 0]], "elements": n, "section": "s"}],
            "supports": [{"at": "b:start", "fix": "all"}],
            "loads": [{"kind": "moment", "at": "b:end", "value": [0, -2 * math.pi * EI / L, 0]}],
            "analysis": {"kind": "static", "steps": steps}}


def test_elements_turned_too_far_are_warned_about_with_their_error(tmp_path):
    path = tmp_path / "rollup.h5"
    results = beamjax.solve(beamjax.load_scene(_rollup(16)), output=path)
    (line,) = results.warnings
    m = re.fullmatch(r"beams\.b\.elements: its 16 elements turn by up to ([\d.]+)° each \(load factor 1\); "
                     r"the 2-node element's error grows like α²/6, about ([\d.]+)% of the response here; "
                     r"about (\d+) elements keep it below 1 %", line)
    assert m, line
    turn, estimate, need = math.radians(float(m[1])), float(m[2]) / 100, int(m[3])
    true_error = np.linalg.norm(results["beams/b/x"][-1, -1]) / L  # the exact tip is at the clamp
    print(f"\n16-element roll-up: turn {math.degrees(turn):.1f}° per element, estimate {estimate:.4f}, "
          f"tip error / L {true_error:.4f}")
    assert abs(estimate / true_error - 1) < 0.15
    assert need == math.ceil(16 * turn / TURN_WARNING) and 16 < need < 40
    assert read_results(path).warnings == (line,)


def test_a_roll_up_of_too_few_elements_says_that_elements_not_load_steps_are_missing():
    failed = beamjax.solve(beamjax.load_scene(_rollup(4)), throw=False)
    assert failed.status == "failed" and 0.55 < failed["time"][-1] < 0.7
    m = re.search(r"The elements of beam b had turned by up to (\d+)° each at load factor [\d.]+: the "
                  r"2-node element cannot follow much more than this, so more load steps do not help; "
                  r"about (\d+) elements \(beams.b.elements\) would carry the full load", failed.message)
    assert m, failed.message
    assert "Try more load steps" not in failed.message and 60 < int(m[1]) < 90
    enough = beamjax.solve(beamjax.load_scene(_rollup(int(m[2]))))
    assert enough.status == "success" and enough.warnings == ()
    assert np.linalg.norm(enough["beams/b/x"][-1, -1]) / L < 0.01


def _pendulum(dt, kind="dynamic"):
    d = {"materials": {"steel": {"kind": "isotropic", "E": E, "nu": NU, "density": 7850.0}},
         "sections": {"s": {"shape": "rectangle", "width": B, "height": H, "material": "steel"}},
         "beams": [{"name": "link", "points": [[0, 0, 0], [L, 0, 0]], "elements": 16, "section": "s"}],
         "joints": [{"kind": "hinge", "a": "ground", "b": "link:start", "axis": [0, 1, 0]}],
         "gravity": {"g": [0, 0, -9.81]},
         "analysis": {"kind": "dynamic", "t_end": 1.0, "dt": dt}}
    if kind == "modal":  # the link clamped: the cantilever whose period the warning estimates
        d.pop("joints"), d.pop("gravity")
        d["supports"] = [{"at": "link:start", "fix": "all"}]
        d["analysis"] = {"kind": "modal", "modes": 1}
    return d


def test_a_time_step_too_long_for_the_first_bending_mode_is_warned_about():
    from beamjax.model import bending_period

    scene = beamjax.load_scene(_pendulum(1e-3))
    assert scene.warnings() == []
    period = bending_period(scene.sections()["s"], L)
    f1 = float(beamjax.solve(beamjax.load_scene(_pendulum(0, "modal")))["modal/frequencies"][0])
    assert abs(period * f1 - 1) < 0.01, (period, 1 / f1)  # the clamped link's first mode
    (line,) = beamjax.load_scene(_pendulum(0.1)).warnings()
    assert line.startswith(f"analysis.dt: 0.1 s is more than 1/10 of the period of beam link's first "
                           f"bending mode (about {period:.4g} s, as a cantilever of its length)")
    assert line.endswith(f"a dt of {period / 20:.3g} s or less follows it")
