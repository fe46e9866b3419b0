"""The Andersen–Pesavento–Wang quasi-steady model of a falling plate (J. Fluid Mech. 541, 2005).

A 2-D plate falls in a vertical plane. The state is in the BODY frame: velocity ``(u, v)`` (u along the chord,
v along the normal), plate angle ``theta`` from horizontal and angular velocity ``omega``; we add the lab position
``(x, y)`` (y up) so the solver integrates it too. Everything is dimensionless: lengths in half-chords, velocities in
the characteristic speed, time accordingly. ``inertia`` is the dimensionless moment of inertia I*.

    I*·u̇        = (I* + 1)·ω·v − Γ·v − sin θ − F_u
    (I* + 1)·v̇  = −I*·ω·u + Γ·u − cos θ − F_v
    ¼(I* + ½)·ω̇ = −u·v − τ
    Γ = (2/π)(−C_T·u·v/|V| + C_R·ω),  (F_u, F_v) = (1/π)[A − B(u² − v²)/|V|²]·|V|·(u, v),  τ = (μ1 + μ2|ω|)ω

With the paper's fitted constants, I* ≈ 0.5–1.1 flutters and I* ≳ 1.3 tumbles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

C_T, C_R, A_DRAG, B_DRAG, MU1, MU2 = 1.2, np.pi, 1.4, 1.0, 0.2, 0.2


def apw_rhs(t: float, s: np.ndarray, inertia: float) -> list[float]:
    """Right-hand side of the model for the state ``[u, v, omega, theta, x, y]``."""
    u, v, w, th = float(s[0]), float(s[1]), float(s[2]), float(s[3])  # scalar math is ~4x faster
    speed = math.hypot(u, v)
    if speed < 1e-9:  # at rest the aerodynamic terms vanish; avoid 0/0
        gamma, fu, fv = 2.0 / math.pi * C_R * w, 0.0, 0.0
    else:
        gamma = 2.0 / math.pi * (-C_T * u * v / speed + C_R * w)
        k = (A_DRAG - B_DRAG * (u * u - v * v) / (speed * speed)) * speed / math.pi
        fu, fv = k * u, k * v
    tau = (MU1 + MU2 * abs(w)) * w
    i = inertia
    c, sn = math.cos(th), math.sin(th)
    du = ((i + 1.0) * w * v - gamma * v - sn - fu) / i
    dv = (-i * w * u + gamma * u - c - fv) / (i + 1.0)
    dw = 4.0 / (i + 0.5) * (-u * v - tau)
    return [du, dv, dw, w, u * c - v * sn, u * sn + v * c]


@dataclass(frozen=True)
class Fall:
    """A solved fall: call :meth:`at` for the pose at dimensionless times."""

    inertia: float
    t_end: float
    _sol: object

    def at(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """Pose at times ``t`` (dimensionless): ``x, y`` (half-chords, y up), ``theta`` (rad), ``omega``."""
        u, v, w, th, x, y = self._sol(np.asarray(t, dtype=np.float64))
        return {"x": x, "y": y, "theta": th, "omega": w, "u": u, "v": v}


def simulate(
    *, inertia: float, t_end: float, theta0: float = np.pi / 4, u0: float = 0.1, v0: float = 0.1,
    omega0: float = 0.1, rtol: float = 1e-8, atol: float = 1e-10,
) -> Fall:
    """Integrate the model from rest-like initial conditions up to ``t_end`` with a dense solution."""
    if inertia <= 0:
        raise ValueError("inertia must be > 0")
    from scipy.integrate import solve_ivp  # here: 0.15 s to import, and every command's parser imports us

    sol = solve_ivp(
        apw_rhs, (0.0, t_end), [u0, v0, omega0, theta0, 0.0, 0.0], args=(inertia,),
        method="DOP853", rtol=rtol, atol=atol, dense_output=True,
    )
    if not sol.success:
        raise RuntimeError(f"the falling-plate integration failed: {sol.message}")
    return Fall(inertia, t_end, sol.sol)
