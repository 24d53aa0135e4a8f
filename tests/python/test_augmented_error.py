"""The augmented-error anti-windup (`augmented_error = true`) through every interface: its
auxiliary state and the adaptation rates are their definitions, the partials match central
differences, an unsaturated run is the paper's bit for bit, and closed loops agree across the
interfaces."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from controller_me import abi_instance, assert_partials_match, buf, me_instance
from heli2dof.spec.config import RunSpec
from heli2dof.masters.cosim import simulate
from heli2dof.masters.memaster import simulate_me

W = [f"W_hat_{i}_{j}" for i in range(1, 6) for j in (1, 2)]
G = [f"g_hat_{a}_{b}" for a in (1, 2) for b in (1, 2)]
XI = ["xi_theta", "xi_psi"]
# A point far from the reference (the built-in one starts at rest at 0): saturated outputs.
FAR = [0.45, -0.6, 1.5, -2.0]


def spec(law: str = "srasmc", **controller: Any) -> RunSpec:
    return RunSpec(scenario="S1", variant="step", law=law, title="step", step=1e-3, stop_time=2.0,
                   controller={"reference": "step", **controller})


def phi(x: list[float]) -> np.ndarray:
    th, _, dth, dps = x
    s, c = np.sin(th), np.cos(th)
    return np.array([c, dth, dps * dps * s * c, dps, dps * dth * s * c])


@pytest.mark.parametrize("fmi", [2, 3])
def test_model_exchange_rates_are_the_definitions(fmu_dir: Path, fmi: int) -> None:
    on = me_instance(fmu_dir, fmi, {"augmented_error": True}, FAR)
    # The same controller without the clamp: its voltages are the law's u_raw.
    raw = me_instance(fmu_dir, fmi, {"Vp_max": 1000.0, "Vy_max": 1000.0}, FAR)
    try:
        n = on.n_states()
        assert n == 16
        x, xp = buf(n)
        on.get_states(xp, n)
        assert np.all(x[14:] == 0.0)  # xi starts at 0
        rng = np.random.default_rng(2)
        u = np.array(on.get_real(on.vrs(["Vp", "Vy"])))
        u_raw = np.array(raw.get_real(raw.vrs(["Vp", "Vy"])))
        assert np.all(np.abs(u) == 24.0) and np.all(np.abs(u_raw) > 24.0), (u, u_raw)
        k = np.array(on.get_real(on.vrs(["K_theta", "K_psi"])))
        gamma1 = np.array(on.get_real(on.vrs([f"Gamma1_{i}" for i in range(1, 6)])))
        gamma2 = np.array(on.get_real(on.vrs(["Gamma2_1", "Gamma2_2"])))
        x0 = x.copy()
        for _ in range(5):
            x[:] = x0
            x[14:] = rng.uniform(-0.5, 0.5, 2)
            on.set_states(xp, n)
            d, dp = buf(n)
            on.get_derivatives(dp, n)
            g = x[10:14].reshape(2, 2)  # row-major, like the state vector
            np.testing.assert_allclose(d[14:], -k * x[14:] + g @ (u - u_raw), rtol=1e-12, atol=1e-12)
            s = np.array(on.get_real(on.vrs(["s_theta", "s_psi"])))
            sa = s - x[14:]
            assert np.linalg.norm(sa) > 0.02  # outside the dead zone and its ramp
            # eq. (11) with s - xi in place of s: Gamma1 phi (s - xi)^T, Gamma2 u (s - xi)^T.
            np.testing.assert_allclose(d[:10], np.outer(gamma1 * phi(FAR), sa).ravel(), rtol=1e-12)
            np.testing.assert_allclose(d[10:14], np.outer(gamma2 * u, sa).ravel(), rtol=1e-12)
    finally:
        on.close()
        raw.close()


def test_directional_derivatives_at_a_saturated_point_match_central_differences(
        fmu_dir: Path, tmp_path: Path) -> None:
    from fmi2_abi import Fmu
    from test_model_exchange import jacobian_fd, knowns_and_unknowns, set_states, states

    fmu = Fmu(fmu_dir / "Heli2DofController.fmu", tmp_path)
    # Only the pitch channel saturated, so that both kinds of row are in the Jacobian.
    i = abi_instance(fmu, ["augmented_error", "projection"], {"Vp_max": 1.0, "W_hat_radius": 0.1}, [0.01, 0.02, 0.03, -0.02])
    try:
        x = states(i, fmu.n_states)
        x[14:] = [0.03, -0.02]
        x[:10] = list(np.array(x[:10]) + 0.095 * np.sign(np.arange(10) - 4.5) / np.sqrt(10))
        set_states(i, x)
        st, (vp, vy) = i.get_real([fmu.vr["Vp"], fmu.vr["Vy"]])
        assert abs(vp) == 1.0 and abs(vy) < 24.0
        knowns, unknowns = knowns_and_unknowns(fmu)
        exact, fd = jacobian_fd(fmu, i, knowns, unknowns)
        assert_partials_match(exact, fd, knowns, unknowns)
        # The auxiliary state's rows: -K on itself, nothing on the other channel's xi, and the
        # clamping's excess through g_hat.
        r, q = unknowns.index("der_xi_theta"), unknowns.index("der_xi_psi")
        assert exact[r, knowns.index("xi_theta")] == -20.0 and exact[q, knowns.index("xi_psi")] == -20.0
        assert exact[r, knowns.index("xi_psi")] == 0.0 and exact[r, knowns.index("g_hat_1_1")] != 0.0
        # The rates see xi through s - xi.
        assert exact[unknowns.index("der_W_hat_1_1"), knowns.index("xi_theta")] != 0.0
    finally:
        i.free()


@pytest.mark.parametrize("route", ["cs2", "cs3", "me2", "me3"])
def test_closed_loop_with_the_augmented_error(fmu_dir: Path, route: str) -> None:
    fmi = int(route[-1])

    def run(s: RunSpec) -> dict[str, np.ndarray]:
        return (simulate(s, fmu_dir, fmi) if route.startswith("cs") else simulate_me(s, fmu_dir, fmi=fmi)).columns

    on = run(spec(augmented_error=True))
    xi = np.column_stack([on[n] for n in XI])
    sat = on["saturated"]
    assert sat.any() and np.all(np.isfinite(xi))
    # xi is excited by the clamping only: 0 until the output first saturates, not 0 after.
    first = int(np.argmax(sat))
    assert np.all(xi[: first + 1] == 0.0) and np.abs(xi[first + 2:]).max() > 0.0
    # After the last saturated point it decays as e^(-K t) (K = 20 1/s): by 0.5 s to e^-10.
    last = len(sat) - 1 - int(np.argmax(sat[::-1]))
    t = on["time"]
    later = t > t[last] + 0.5
    assert later.any() and np.abs(xi[later]).max() <= np.abs(xi).max() * np.exp(-9.5)
    if route == "cs2":
        # The adaptation differs from the paper's law on this run...
        paper = run(spec())
        assert not np.array_equal(paper["W_hat_1_1"], on["W_hat_1_1"])
        # ... and not on a run that never saturates, where xi stays exactly 0.
        free = RunSpec(scenario="S1", variant="", law="srasmc", title="S1", step=1e-3, stop_time=2.0)
        a, b = simulate(free, fmu_dir, 2).columns, run(RunSpec(**{**free.__dict__, "controller": {"augmented_error": True}}))
        assert not a["saturated"].any()
        for n in W + G + ["Vp", "Vy", "theta", "psi"]:
            assert np.array_equal(a[n], b[n]), n
        assert np.all(b["xi_theta"] == 0.0)
    if route == "cs3":
        ref = simulate(spec(augmented_error=True), fmu_dir, 2).columns
        for n in W + G + XI + ["Vp", "Vy", "theta", "psi"]:
            assert np.array_equal(on[n], ref[n]), n
