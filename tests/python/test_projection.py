"""Parameter projection (`projection = true`) through every interface: the estimates stay in
their balls in closed loop, the Model Exchange rates are the projection operator applied to the
unprojected rates, and its exact partials match central differences."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from controller_me import abi_instance, assert_partials_match, buf, me_instance
from fmpy import read_model_description
from heli2dof.spec.config import RunSpec
from heli2dof.masters.cosim import simulate
from heli2dof.fmi.errors import FmuError
from heli2dof.fmi.fmi2 import open_instance
from heli2dof.masters.memaster import simulate_me

W = [f"W_hat_{i}_{j}" for i in range(1, 6) for j in (1, 2)]
G = [f"g_hat_{a}_{b}" for a in (1, 2) for b in (1, 2)]
# Unequal adaptation gains, so that the Γ weighting of the operator shows.
GAINS = {"Gamma1_1": 1e3, "Gamma1_2": 2e2, "Gamma1_3": 5e2, "Gamma1_4": 1e3, "Gamma1_5": 30.0,
         "Gamma2_1": 2.5, "Gamma2_2": 0.7}


def sigma_min(g: np.ndarray) -> float:
    return float(np.linalg.svd(g, compute_uv=False)[-1])


def operator(theta: np.ndarray, center: np.ndarray, y: np.ndarray, gamma: np.ndarray, radius: float,
             eps: float) -> tuple[np.ndarray, bool]:
    """The smooth projection operator as docs/decisions.md writes it."""
    d = theta - center
    r = (1.0 - eps) * radius
    f = (d @ d - r * r) / (radius * radius - r * r)
    grad = 2.0 * d / (radius * radius - r * r)
    if f > 0 and grad @ y > 0:
        return y - f * (gamma * grad) * (grad @ y) / (grad @ (gamma * grad)), True
    return y, False


def step_spec(**controller: Any) -> RunSpec:
    """The wind-up case: a step reference against the 24-V limit, where the paper's law's
    estimates run away (S1_step in the report)."""
    return RunSpec(scenario="S1", variant="step", law="srasmc", title="step", step=1e-3, stop_time=2.0,
                   controller={"reference": "step", **controller})


def balls(cols: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, float]:
    w = np.column_stack([cols[n] for n in W])
    g = np.column_stack([cols[n] for n in G])
    g0 = g[0].reshape(2, 2)
    return np.linalg.norm(w - w[0], axis=1), np.linalg.norm(g - g[0], axis=1), sigma_min(g0)


@pytest.mark.parametrize("route", ["cs2", "cs3", "me2", "me3"])
def test_projection_keeps_the_estimates_in_their_balls_in_closed_loop(fmu_dir: Path, route: str) -> None:
    on = {"projection": True, "W_hat_radius": 3.0, "g_hat_radius_fraction": 0.5, "projection_tolerance": 0.2}
    fmi = int(route[-1])

    def run(spec: RunSpec) -> dict[str, np.ndarray]:
        return (simulate(spec, fmu_dir, fmi) if route.startswith("cs") else simulate_me(spec, fmu_dir, fmi=fmi)).columns

    cols = run(step_spec(**on))
    dw, dg, smin = balls(cols)
    # Co-Simulation projects onto the ball at every step; a host's solver integrates the
    # operator's flow, which keeps the ball invariant, to its tolerance.
    slack = 1e-12 if route.startswith("cs") else 1e-6
    assert dw.max() <= 3.0 * (1 + slack) and dg.max() <= 0.5 * smin * (1 + slack), (dw.max(), dg.max())
    # It got into the boundary layer: the projection acted.
    assert dw.max() > 0.8 * 3.0
    # g_hat never came closer to the singular matrices than the ball allows.
    g = np.column_stack([cols[n] for n in G]).reshape(-1, 2, 2)
    assert min(sigma_min(x) for x in g[::50]) >= 0.5 * smin * (1 - slack)
    assert np.all(np.isfinite(cols["Vp"])) and np.all(cols["refused_updates"] == 0)
    if route == "cs2":
        # The paper's law on the same run leaves the ball far behind (which is why it exists).
        dw_free, _, _ = balls(run(step_spec()))
        assert dw_free.max() > 100 * 3.0
    if route == "cs3":
        # FMI 3.0 is the same binary and arithmetic: the same run, bit for bit.
        ref = simulate(step_spec(**on), fmu_dir, 2).columns
        for n in W + G + ["Vp", "Vy", "theta", "psi"]:
            assert np.array_equal(cols[n], ref[n]), n


@pytest.mark.parametrize("fmi", [2, 3])
def test_model_exchange_rates_are_the_operator_on_the_unprojected_rates(fmu_dir: Path, fmi: int) -> None:
    radius, frac, eps = 0.3, 0.4, 0.5
    # Away from rest and the dead zone (||s|| >> sigma): adaptation on.
    point = [0.05, 0.1, 0.2, -0.1]
    on = me_instance(fmu_dir, fmi, {**GAINS, "projection": True, "W_hat_radius": radius, "g_hat_radius_fraction": frac,
                                    "projection_tolerance": eps}, point)
    off = me_instance(fmu_dir, fmi, GAINS, point)
    try:
        n = on.n_states()
        x, xp = buf(n)
        on.get_states(xp, n)
        center = x.copy()
        # The state vector is the estimates, row-major, then the augmented error's xi.
        md = read_model_description(str(fmu_dir / "Heli2DofController.fmu"))
        assert [d.variable.derivative.name for d in md.derivatives] == W + G + ["xi_theta", "xi_psi"]
        rng = np.random.default_rng(3)
        wi = np.arange(10)
        gi = np.arange(10, 14)
        gamma_w = np.array([GAINS[f"Gamma1_{i}"] for i in range(1, 6) for _ in (1, 2)])
        gamma_g = np.array([GAINS[f"Gamma2_{a}"] for a in (1, 2) for _ in (1, 2)])
        g_radius = frac * sigma_min(center[gi].reshape(2, 2))
        active = 0
        for _ in range(200):
            # A point inside, in the boundary layer or just outside each ball.
            dw = rng.standard_normal(10)
            dg = rng.standard_normal(4)
            theta = center.copy()
            theta[wi] += dw / np.linalg.norm(dw) * radius * rng.uniform(0.3, 1.05)
            theta[gi] += dg / np.linalg.norm(dg) * g_radius * rng.uniform(0.3, 1.05)
            der = []
            for inst in (on, off):
                x[:] = theta
                inst.set_states(xp, n)
                d, dp = buf(n)
                inst.get_derivatives(dp, n)
                der.append(d.copy())
            for idx, gamma, rad in ((wi, gamma_w, radius), (gi, gamma_g, g_radius)):
                expect, act = operator(theta[idx], center[idx], der[1][idx], gamma, rad, eps)
                active += act
                np.testing.assert_allclose(der[0][idx], expect, rtol=1e-10, atol=1e-10)
        assert active > 100, active
    finally:
        on.close()
        off.close()


def test_bad_projection_settings_are_refused_with_their_name(fmu_dir: Path) -> None:
    for params, needle in (({"g_hat_radius_fraction": 1.0}, "g_hat_radius_fraction"),
                           ({"W_hat_radius": 0.0}, "W_hat_radius"),
                           ({"projection_tolerance": 0.0}, "projection_tolerance")):
        c = open_instance(fmu_dir, "Heli2DofController", "controller", 2, False)
        try:
            c.instantiate()
            c.setup(0.0, 10.0)
            c.enter_init()
            with pytest.raises(FmuError) as e:
                c.set({"projection": True, **params})
            assert needle in str(e.value)
        finally:
            c.close()


def test_directional_derivatives_with_the_projection_acting_match_central_differences(
        fmu_dir: Path, tmp_path: Path) -> None:
    from fmi2_abi import Fmu
    from test_model_exchange import jacobian_fd, knowns_and_unknowns, set_states, states

    fmu = Fmu(fmu_dir / "Heli2DofController.fmu", tmp_path)
    params = {"W_hat_radius": 0.3, "g_hat_radius_fraction": 0.4, "projection_tolerance": 0.5, **GAINS}
    i = abi_instance(fmu, ["projection"], params, [0.05, 0.1, 0.2, -0.1])
    try:
        x0 = np.array(states(i, fmu.n_states))
        sigma_g = sigma_min(x0[10:14].reshape(2, 2))
        knowns, unknowns = knowns_and_unknowns(fmu)
        rng = np.random.default_rng(11)
        compared = 0
        for _ in range(6):
            # Both estimates in their boundary layers, where the operator is smooth but acting.
            x = x0.copy()
            dw, dg = rng.standard_normal(10), rng.standard_normal(4)
            x[:10] += dw / np.linalg.norm(dw) * 0.3 * 0.8
            x[10:14] += dg / np.linalg.norm(dg) * 0.4 * sigma_g * 0.8
            set_states(i, list(x))
            exact, fd = jacobian_fd(fmu, i, knowns, unknowns)
            assert_partials_match(exact, fd, knowns, unknowns)
            # The state columns of the rates are not zero only because of the projection.
            rows = [unknowns.index(f"der_{n}") for n in W]
            cols = [knowns.index(n) for n in W]
            compared += int(np.any(exact[np.ix_(rows, cols)] != 0.0))
        assert compared >= 3, compared
    finally:
        i.free()
