"""Gradients of a transient solve: the composite bi-pendulum's tip position at t = T with
respect to its ply angles and its ply thickness, reverse mode, against central finite differences of
the same solve (h = 1e-2 degrees for angles, 1e-5 m for the thickness; Newton tolerance 1e-12 so that
the FD quotients of the small x-derivatives are not round-off).

A small version of examples/bipendulum.toml (the same links, sections and hinges; 2 elements per
link, 10 steps of 0.01 s) so that the reverse-mode program (the checkpointed scan of implicitly
differentiated generalized-α steps) compiles in about a minute. (Forward mode through the same
implicit rule is checked on statics in tests/validation/test_design.py; the transient jvp compiles the same
rule without the transposition.)
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import shared

import beamjax
from beamjax.scene import load_scene

pytestmark = pytest.mark.slow  # compiles reverse-mode or long transient programs

EXAMPLE = shared.EXAMPLES / "bipendulum.toml"


@pytest.fixture(scope="module")
def pendulum():
    import tomllib

    data = tomllib.loads(EXAMPLE.read_text())
    for beam in data["beams"]:
        beam["elements"] = 2
    # the paper's iteration matrix finds each root (a smaller program to compile); the derivative
    # uses the full tangent whatever the iteration matrix
    data["analysis"].update({"t_end": 0.1, "dt": 0.01, "tolerance": 1e-12, "iteration_matrix": "paper"})
    data.pop("output", None)
    scene = load_scene(data)
    lam = next(iter(scene.structure["laminates"]))
    link = scene.beam_names[-1]

    def tip(x):
        s = scene.set(f"laminates.{lam}.angles", x[:4]).set(f"laminates.{lam}.thickness", x[4])
        r = beamjax.solve(s)
        return r[f"beams/{link}/x"][-1, -1, jnp.array([0, 2])]

    x0 = jnp.concatenate([jnp.asarray(scene.get(f"laminates.{lam}.angles")),
                          jnp.asarray(scene.get(f"laminates.{lam}.thickness")).reshape(1)])
    return scene, tip, x0


def test_bipendulum_tip_gradient_matches_finite_differences(pendulum):
    scene, tip, x0 = pendulum
    f = jax.jit(tip)
    J = np.asarray(jax.jit(jax.jacrev(tip))(x0))
    steps = np.array([1e-2] * 4 + [1e-5])
    fd = np.stack([(np.asarray(f(x0.at[i].add(h))) - np.asarray(f(x0.at[i].add(-h)))) / (2 * h)
                   for i, h in enumerate(steps)], axis=1)
    print("\nbi-pendulum tip (x, z) at t = 0.1 s: d/d(4 ply angles [per degree], ply thickness [per m])")
    print("  reverse:", np.array2string(J, precision=5))
    print("  FD:     ", np.array2string(fd, precision=5))
    scale = np.max(np.abs(fd), axis=1, keepdims=True)
    # FD round-off: the positions (≈ 20 m) are stored to eps·|x|, so a quotient over 2h carries
    # ≈ eps·|x|/h; it matters only for d x_tip / d thickness (≈ 5e-8 per m: the rigid swing does not
    # depend on the thickness, which scales mass and stiffness alike)
    noise = 4 * np.finfo(float).eps * np.abs(np.asarray(f(x0)))[:, None] / steps[None, :]
    err = np.abs(J - fd) / scale
    print(f"  relative differences (to the largest entry of each row): {np.array2string(err, precision=2)}")
    print(f"  FD round-off bound / row scale: {np.array2string(noise / scale, precision=2)}")
    assert np.all(np.abs(J - fd) <= 1e-5 * scale + noise)
    assert np.all(err[:, :4] < 1e-5) and err[1, 4] < 1e-5
    # the derivatives are far above the FD noise (the check can fail), the thickness one included
    assert np.all(np.abs(J[1]) > 1e3 * noise[1])
