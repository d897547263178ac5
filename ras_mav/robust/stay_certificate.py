"""A Lyapunov certificate for the stay (the seed paper's future work: station keeping).

In the target the setpoint is a fixed settle point (a_ref = 0) and the closed loop of one
axis (closed_loop.py, with the gust filter g' = (w_g - g)/tau_g) is

    x' = A x + B_d wind + E w,   w = (n, w_g),  |n| <= k sigma_n,  |w_g| <= k sigma_g:

the noise as a bounded measurement perturbation and the gust as a bounded signal of the
gust's bandwidth (|g| <= k sigma_g too). The constant wind only moves the equilibrium,
x_eq = -A⁻¹ B_d wind; the certificate is about x~ = x - x_eq. With Ē = E diag(bounds) and
m the number of non-zero channels, let X > 0 solve the shifted Lyapunov equation

    (A + α/2 I) X + X (A + α/2 I)' + (m/α) Ē Ē' = 0,    0 < α < 2 min(-Re λ(A)),

and P = X⁻¹, V = x~' P x~. Then A'P + PA = -αP - (m/α) PĒĒ'P, and for any |w~_i| <= 1
(w = diag(bounds) w~, so |w~|² <= m):

    dV/dt = -αV - (m/α)|Ē'P x~|² + 2 x~'PĒ w~ <= -α(V - 1),

by 2ab <= (m/α) a² + (α/m) b². So V(t) - 1 <= (V(0) - 1) e^{-αt}: {V <= 1} is invariant,
every level {V <= 1 + ε} has dV/dt <= -αε < 0 on its boundary, and states outside are
attracted. The projection on any output c x + D w is at most its value at x_eq plus
sqrt(c X c') + Σ|D_i| bound_i; on the position error that is the certified half-width
around the settle point. α is chosen to minimise it. The model is linear, so the
certificate also checks that nothing saturates inside the set (command within u_max,
ground correction and its integral within their clip): then the linear model is the
vehicle's exact law there. docs/robust-flight.md has the derivation and the numbers."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from ras_mav.frames import FieldFrame
from ras_mav.model import Box, Target
from ras_mav.robust.air import Air
from ras_mav.robust.closed_loop import Loop, StateSpace, closed_loop, with_gust_filter
from ras_mav.robust.tube import K_SIGMA


@dataclass(frozen=True)
class StayCertificate:
    """The certified invariant ellipsoid of one axis, {x: (x - x_eq)' P (x - x_eq) <= 1}.

    states: names of the state components (closed_loop.py, plus the gust filter's "g");
    e and ev are the position and velocity errors from the settle point. X = P⁻¹ is the
    ellipsoid's shape; x_eq_per_wind the equilibrium per m/s² of wind on this axis (the
    constant wind moves the centre; with an integrator in the loop not in position).
    Bounds held: |wind| <= wind_mps2, |w_gust| <= gust_bound_mps2, |n| <= n_bound_m.
    pos_halfwidth_m / vel_halfwidth_mps: the largest |e| / |ev| in the set for any wind
    component up to wind_mps2; u_peak_mps2 / fb_peak_m: the largest feedback command and
    ground correction there. room_m: distances from the settle point to the target's
    edges (x, y); scale_max: the largest factor on the whole air (wind, gust, noise) for
    which the set still fits and nothing saturates; d_max_mps2 = scale_max (wind + gust).
    """

    X: np.ndarray
    x_eq_per_wind: np.ndarray
    states: tuple[str, ...]
    alpha_per_s: float
    wind_mps2: float
    gust_bound_mps2: float
    n_bound_m: float
    pos_halfwidth_m: float
    vel_halfwidth_mps: float
    u_peak_mps2: float
    fb_peak_m: float
    linear_valid: bool
    room_m: tuple[float, float]
    scale_max: float
    v_tol_mps: float | None = None

    @property
    def d_max_mps2(self) -> float:
        return self.scale_max * (self.wind_mps2 + self.gust_bound_mps2)

    @property
    def P(self) -> np.ndarray:
        """V's matrix, X⁻¹ (calm air has no ellipsoid: the set is the settle point)."""
        return np.linalg.inv(self.X)

    @property
    def fits(self) -> bool:
        """The certified position set lies inside the target on both axes (and the speed
        within v_tol when given), and the linear model holds inside it."""
        v_ok = self.v_tol_mps is None or self.vel_halfwidth_mps <= self.v_tol_mps
        return self.linear_valid and v_ok and self.pos_halfwidth_m <= min(self.room_m)

    def V(self, x: np.ndarray, wind_mps2: float = 0.0) -> np.ndarray:
        """V(x) = (x - x_eq)' P (x - x_eq) for states x (..., nx) under that wind."""
        dx = np.asarray(x, float) - wind_mps2 * self.x_eq_per_wind
        return np.einsum("...i,ij,...j->...", dx, self.P, dx)

    def describe(self) -> str:
        verdict = "fits in" if self.fits else "does NOT fit in"
        why = "" if self.linear_valid else ", saturates inside the set"
        return (f"stay: certified |e| <= {self.pos_halfwidth_m:.3f} m, |v| <= "
                f"{self.vel_halfwidth_mps:.3f} m/s (wind {self.wind_mps2:.2f}, gust <= "
                f"{self.gust_bound_mps2:.2f} m/s², noise <= {self.n_bound_m:.3f} m); "
                f"{verdict} the target (room {min(self.room_m):.3f} m{why}); holds up to "
                f"{self.scale_max:.2f}x this air")


def settle_margin_default(target: Box | Target) -> float:
    """Half of the target's smaller half-width (field units): 0.25 on the paper's 1x1 box."""
    box = target.box if isinstance(target, Target) else target
    return 0.25 * min(box.x_hi - box.x_lo, box.y_hi - box.y_lo)


def room_in_box(box: Box, settle_xy: tuple[float, float], frame: FieldFrame) -> tuple[float, float]:
    """Distances (metres) from the settle point to the box's nearer edge along x and y."""
    x, y = settle_xy
    return (frame.m_per_unit * min(x - box.x_lo, box.x_hi - x),
            frame.m_per_unit * min(y - box.y_lo, box.y_hi - y))


def station_keeping(loop: Loop, air: Air) -> StateSpace:
    """The station-keeping loop (a_ref = 0) with the air's gust filter: inputs d (the
    constant wind), n (noise), w_gust (the gust filter's bounded drive)."""
    ss = with_gust_filter(closed_loop(loop), max(air.gust_tau_s, 1e-6))
    return ss.sub(("d_mps2", "n_m", "w_gust_mps2"), ("e_m", "ev_mps", "u_fb_mps2", "fb_m"))


def _unit_solutions(A: np.ndarray, E: np.ndarray, alpha: float) -> list[np.ndarray]:
    """Y_i solving (A + α/2) Y + Y (A + α/2)' + E_i E_i' = 0, one per column of E."""
    As = A + 0.5 * alpha * np.eye(A.shape[0])
    return [solve_continuous_lyapunov(As, -np.outer(E[:, i], E[:, i])) for i in range(E.shape[1])]


def _shape(A: np.ndarray, E: np.ndarray, bounds: np.ndarray, alpha: float) -> np.ndarray:
    """X of the invariant ellipsoid for inputs |w_i| <= bounds_i at rate α."""
    m = max(1, int(np.count_nonzero(bounds)))
    Ys = _unit_solutions(A, E, alpha)
    X = np.zeros_like(Ys[0])
    for b, Y in zip(bounds, Ys, strict=True):
        X += (m / alpha) * b * b * Y
    return X


def _best_alpha(A: np.ndarray, objective: Callable[[float], float]) -> float:
    """α in (0, 2 min(-Re λ)) minimising objective(α) (grid, then a bounded refinement)."""
    hi = 2.0 * float(np.min(-np.linalg.eigvals(A).real))
    grid = hi * np.geomspace(1e-3, 0.999, 40)
    vals = [objective(float(a)) for a in grid]
    k = int(np.argmin(vals))
    from scipy.optimize import minimize_scalar  # here: scipy.optimize costs each process
    #                                             that loads a mission a fifth of a second
    res = minimize_scalar(objective, bounds=(grid[max(0, k - 1)], grid[min(len(grid) - 1, k + 1)]),
                          method="bounded", options={"xatol": 1e-6 * hi})
    return float(res.x) if float(res.fun) <= vals[k] else float(grid[k])


def certify_stay(air: Air, loop: Loop, room_m: tuple[float, float],
                 k_sigma: float = K_SIGMA, u_max_mps2: float = 1.0,
                 v_tol_mps: float | None = None) -> StayCertificate:
    """Certify station keeping at a settle point with `room_m` (metres, per field axis) to
    the target's edges, in the air's constant wind (any component up to |wind|) with a
    gust drive |w_gust| <= k sigma_gust and noise |n| <= k sigma_n.

    The same per-axis certificate holds on both horizontal axes (same loop; the wind's
    magnitude bounds each component), so the certified 2-D position set is the product of
    the two projections: a square of half-width pos_halfwidth_m around the settle point.
    """
    ss = station_keeping(loop, air)
    if not ss.stable:
        raise ValueError(f"{loop.describe()}: the station-keeping loop is unstable")
    i_d = ss.inputs.index("d_mps2")
    bounded = [ss.inputs.index("n_m"), ss.inputs.index("w_gust_mps2")]
    bounds = np.array([k_sigma * air.noise_pos_m, k_sigma * air.gust_mps2])
    E = ss.B[:, bounded]
    ie, iv = ss.states.index("e"), ss.states.index("ev")
    shape_bounds = bounds if np.any(bounds > 0) else np.ones(2)  # calm: shape only
    alpha = _best_alpha(ss.A, lambda a: float(_shape(ss.A, E, shape_bounds, a)[ie, ie]))
    X = _shape(ss.A, E, bounds, alpha)
    x_eq = -np.linalg.solve(ss.A, ss.B[:, i_d])  # per m/s² of wind
    W = air.wind_mps2

    def peak(output: str) -> float:
        c, d = ss.row(output)
        return (W * abs(float(c @ x_eq) + float(d[i_d])) + math.sqrt(max(0.0, float(c @ X @ c)))
                + float(np.abs(d[bounded]) @ bounds))

    pos = W * abs(x_eq[ie]) + math.sqrt(X[ie, ie])
    u_peak, fb_peak = peak("u_fb_mps2"), peak("fb_m")
    g = loop.ground
    z_peak = 0.0
    if "z" in ss.states:
        iz = ss.states.index("z")
        z_peak = g.ki_per_s * (W * abs(x_eq[iz]) + math.sqrt(X[iz, iz]))
    vel = W * abs(x_eq[iv]) + math.sqrt(X[iv, iv])
    limits = [(pos, min(room_m)), (u_peak, u_max_mps2)]
    if v_tol_mps is not None:
        limits.append((vel, v_tol_mps))
    if g.max_m > 0:
        limits += [(fb_peak, g.max_m), (z_peak, g.max_m)]
    scale = min((lim / val if val > 0 else math.inf) for val, lim in limits)
    return StayCertificate(
        X=X, x_eq_per_wind=x_eq, states=ss.states, alpha_per_s=alpha, wind_mps2=W,
        gust_bound_mps2=float(bounds[1]), n_bound_m=float(bounds[0]),
        pos_halfwidth_m=float(pos), vel_halfwidth_mps=float(vel),
        u_peak_mps2=u_peak, fb_peak_m=fb_peak,
        linear_valid=u_peak <= u_max_mps2 and (g.max_m <= 0 or max(fb_peak, z_peak) <= g.max_m),
        room_m=(float(room_m[0]), float(room_m[1])), scale_max=scale, v_tol_mps=v_tol_mps)
