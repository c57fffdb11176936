"""The tailoring example (examples/tailoring_cas_spar.toml), with its answer found in advance by a
dense sweep: a CAS box spar whose tip twist per unit tip force (at the service load) is maximised
over its lay-up angle θ ([θ]_4 top and left, [−θ]_4 bottom and right), subject to the Tsai–Wu index
<= 1 under the design load and EI2 >= EI_MIN. The twist coupling peaks near θ = 32°, beyond the
angle where the strength constraint becomes active, so the constrained optimum is that crossing."""

import pathlib

import jax.numpy as jnp
import numpy as np

from beamjax.design import Constraint, optimize, sweep
from beamjax.scene import load_scene

EXAMPLE = pathlib.Path(__file__).resolve().parents[1] / "examples" / "tailoring_cas_spar.toml"
P_DESIGN, SERVICE = 1.8e6, 1  # the design tip force; the stored step of the service load (0.25)
EI_MIN = 2.0e9


def design(x):
    return {"laminates.plus.angles": jnp.full(4, x["theta"]), "laminates.minus.angles": jnp.full(4, -x["theta"])}


def twist_per_force(results):
    """Tip twist per unit tip force at the service load, rad per GN (negative for +θ on top)."""
    return results["beams/spar/rotation"][SERVICE, -1, 0] / (0.25 * P_DESIGN) * 1e9


CONSTRAINTS = [
    Constraint(lambda r: jnp.max(r["beams/spar/failure/tsai_wu"][-1]), upper=1.0, name="Tsai-Wu"),
    Constraint(lambda r, s: s.sections()["box"].effective()["EI2"], lower=EI_MIN, name="EI2"),
]


def test_constrained_tailoring_optimum_equals_the_dense_sweep_optimum():
    scene = load_scene(EXAMPLE)
    thetas = np.linspace(0.0, 90.0, 46)  # 2° apart
    sw = sweep(scene, {"laminates.plus.angles": np.repeat(thetas[:, None], 4, 1),
                       "laminates.minus.angles": -np.repeat(thetas[:, None], 4, 1)})
    twist = sw.data["beams/spar/rotation"][:, SERVICE, -1, 0] / (0.25 * P_DESIGN) * 1e9
    tsai = sw.data["beams/spar/failure/tsai_wu"][:, -1].max(axis=1)
    ei2 = np.array([float(scene.set("laminates.plus.angles", [t] * 4).set("laminates.minus.angles", [-t] * 4)
                          .sections()["box"].effective()["EI2"]) for t in thetas])
    feasible = (tsai <= 1.0) & (ei2 >= EI_MIN)
    assert not feasible[np.argmin(twist)], "the unconstrained optimum must be infeasible for this example"
    # the sweep's constrained optimum: the feasible grid point of largest coupling, at the edge of
    # the feasible interval; the edge itself by quadratic interpolation of the Tsai-Wu index
    i = int(np.argmin(np.where(feasible, twist, np.inf)))
    assert feasible[i] and not feasible[i + 1] and tsai[i + 1] > 1.0
    a, b, c = np.polyfit(thetas[i - 1:i + 2], tsai[i - 1:i + 2] - 1.0, 2)
    theta_sweep = max(np.roots([a, b, c]), key=lambda r: -abs(r - thetas[i])).real
    assert thetas[i] <= theta_sweep <= thetas[i + 1]

    out = optimize(scene, twist_per_force, {"theta": (0.0, 90.0)}, design=design, start={"theta": 15.0},
                   constraints=CONSTRAINTS)
    theta = float(out.x["theta"])
    print(f"\nsweep optimum θ = {theta_sweep:.4f}° (grid {thetas[i]:.0f}°: twist {twist[i]:.5f} rad/GN, "
          f"Tsai-Wu {tsai[i]:.4f}); optimize θ = {theta:.4f}°\n{out.report()}")
    assert out.converged, out.message
    assert abs(theta - theta_sweep) < 0.25  # an eighth of the sweep's spacing
    assert out.active["Tsai-Wu"] and not out.active["EI2"]
    assert abs(out.constraints["Tsai-Wu"]) < 1e-5 and out.constraints["EI2"] < 0
    # the optimum is better than every feasible grid point, and feasible
    assert out.history[out.runs[out.best].best] <= twist[i] + 1e-9
