"""Typical-section structures: 3-DOF plunge/pitch/flap and 2-DOF pitch-plunge surface.

Parameters are dimensionless as in the aeroelastic literature (semichords, radii of gyration,
uncoupled frequencies); :func:`conner1997` is the wind-tunnel section of Conner, Tang, Dowell
& Virgin (1997, J. Fluids Struct. 11, 89-109) with the values of ``shared/notes/conner1997.md``.

:meth:`TypicalSection.linear_system` assembles the aeroelastic state space at a flight
condition in physical units: state ``[q_dot, q, x_lag]`` with ``q = [h (m), alpha (rad),
beta (rad)]`` (plunge positive down, angles nose/trailing edge up), time in seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .theodorsen import section_aero

__all__ = ["TypicalSection", "SingleDof", "LinearSystem", "DescriptorTerms", "conner1997", "DOF_NAMES"]

DOF_NAMES = ("h", "alpha", "beta")


@dataclass(frozen=True)
class TypicalSection:
    """A typical section, per unit span.

    Parameters
    ----------
    b_m : float
        Semichord.
    a : float
        Elastic axis (pitch pivot) from mid-chord, semichords (-0.5 = quarter chord).
    c : float or None
        Flap hinge from mid-chord, semichords; ``None`` for a 2-DOF section (no flap).
    mass_kgpm : float
        Mass of wing and flap per span (sets the mass ratio).
    mass_ratio_total : float
        Plunging mass over ``mass_kgpm`` (supports move with the plunge).
    x_alpha, r_alpha : float
        Centre of gravity behind the elastic axis and radius of gyration, semichords.
    x_beta, r_beta : float
        Flap centre of gravity behind the hinge and radius of gyration, semichords.
    omega_h, omega_alpha, omega_beta : float
        Uncoupled natural frequencies, rad/s (``omega_beta`` unused without a flap).
    zeta_h, zeta_alpha, zeta_beta : float
        Structural damping ratios.
    span_m : float
        Span the per-span loads are multiplied by to give surface loads (N·m hinge moment).
    """

    b_m: float
    a: float
    c: float | None
    mass_kgpm: float
    mass_ratio_total: float
    x_alpha: float
    r_alpha: float
    omega_h: float
    omega_alpha: float
    zeta_h: float
    zeta_alpha: float
    x_beta: float = 0.0
    r_beta: float = 0.0
    omega_beta: float = 0.0
    zeta_beta: float = 0.0
    span_m: float = 1.0

    @property
    def n_dof(self) -> int:
        return 2 if self.c is None else 3

    @property
    def hinge_dof(self) -> int:
        """Index of the control-surface rotation: flap for 3 DOF, pitch for 2 DOF."""
        return 2 if self.c is not None else 1

    @property
    def dof_names(self) -> tuple[str, ...]:
        return DOF_NAMES[: self.n_dof]

    def mass_ratio(self, rho_kgm3: float) -> float:
        """mu = m / (pi rho b^2)."""
        return self.mass_kgpm / (np.pi * rho_kgm3 * self.b_m**2)

    def hinge_stiffness_nm_per_rad(self) -> float:
        """Dimensional rotational stiffness of the hinge DOF, per span (N·m/rad per m)."""
        m, b = self.mass_kgpm, self.b_m
        if self.c is None:
            return m * b**2 * self.r_alpha**2 * self.omega_alpha**2
        return m * b**2 * self.r_beta**2 * self.omega_beta**2

    def dimensionless_structure(self, rho_kgm3: float):
        """Dimensionless (M_s, D_s, K_s) on xi = [h/b, alpha, beta], time tau = omega_alpha t."""
        mu = self.mass_ratio(rho_kgm3)
        a, c = self.a, (self.c if self.c is not None else 0.0)
        sig = self.omega_h / self.omega_alpha
        xa, ra2 = self.x_alpha, self.r_alpha**2
        xb, rb2 = self.x_beta, self.r_beta**2
        wb = self.omega_beta / self.omega_alpha
        M = np.array([[self.mass_ratio_total, xa, xb],
                      [xa, ra2, (c - a) * xb + rb2],
                      [xb, (c - a) * xb + rb2, rb2]])
        D = 2 * np.diag([sig * self.zeta_h, ra2 * self.zeta_alpha, wb * rb2 * self.zeta_beta])
        K = np.diag([sig**2, ra2, wb**2 * rb2])
        n = self.n_dof
        return mu * M[:n, :n], mu * D[:n, :n], mu * K[:n, :n]

    def descriptor_terms(self, *, hinge_stiffness: bool = True,
                         hinge_stiffness_scale: float = 1.0) -> "DescriptorTerms":
        """The aeroelastic equations in descriptor form, affine in the flight condition.

        :meth:`linear_system` solves ``E s' = A s + B_force f + B_gust w_g`` for ``s'``;
        here the equations are kept unsolved, their force rows multiplied by the density
        (which makes every coefficient a constant or one flight quantity times a constant)
        and the kinematic rows written ``q' = q_dot``. With ``s_a`` the aerodynamic
        factor (``aero_scale``)::

            E = E0 + rho s_a E_rho
            A = A0 + rho U s_a A_rho_u + rho U^2 s_a A_rho_u2 + U A_u
            B_gust = rho U s_a B_gust_rho_u

        The lag rows (Theodorsen's circulation states) are not multiplied by the density
        and their coefficients do not carry ``s_a``, as in :meth:`linear_system`.
        """
        n, nl = self.n_dof, 2
        N = 2 * n + nl
        # rho * mu is m / (pi b^2): the structure at unit density is the density-scaled one
        Ms, Ds, Ks = self.dimensionless_structure(1.0)
        Ks = Ks.copy()
        Ks[self.hinge_dof, self.hinge_dof] *= hinge_stiffness_scale if hinge_stiffness else 0.0
        aero = section_aero(self.a, self.c)
        wa, b = self.omega_alpha, self.b_m
        bw = b * wa  # V = U / bw
        z = lambda: np.zeros((N, N))  # noqa: E731
        E0, E_rho, A0, A_rho_u, A_rho_u2, A_u = z(), z(), z(), z(), z(), z()
        E0[:n, :n] = Ms
        E_rho[:n, :n] = -aero.M_a
        A0[:n, :n] = -Ds
        A0[:n, n:2 * n] = -Ks
        A_rho_u[:n, :n] = aero.D_a / bw
        A_rho_u[:n, 2 * n:] = aero.L_lag / bw
        A_rho_u2[:n, n:2 * n] = aero.K_a / bw**2
        E0[n:2 * n, n:2 * n] = np.eye(n)
        A0[n:2 * n, :n] = np.eye(n)
        E0[2 * n:, 2 * n:] = np.eye(nl)
        E0[2 * n:, :n] = -aero.Q_a
        A_u[2 * n:, :n] = aero.Q_v / bw
        A_u[2 * n:, 2 * n:] = -np.diag(aero.lag_rates) / bw
        # Physical state s = T y (y = [xi', xi, x] in tau = wa t): E_d y' = F_d y becomes
        # (E_d T^-1 / wa) s' = F_d T^-1 s, and the kinematic rows are multiplied by wa S to
        # read q' = q_dot.
        S = np.ones(n)
        S[0] = b
        Tinv = np.diag(1 / np.concatenate([wa * S, S, np.ones(nl)]))
        row = np.ones(N)
        row[n:2 * n] = wa * S
        R = np.diag(row)
        E0, E_rho = R @ E0 @ Tinv / wa, R @ E_rho @ Tinv / wa
        A0, A_rho_u, A_rho_u2, A_u = (R @ M @ Tinv for M in (A0, A_rho_u, A_rho_u2, A_u))
        # A moment (N·m per span) on a rotational DOF, a force (N per span) on h: the
        # dimensionless generalised force times the density is force / (pi b^3 wa^2),
        # moment / (pi b^4 wa^2).
        B_force = np.zeros((N, n))
        B_force[:n, :] = np.diag([1 / (np.pi * b**3 * wa**2)]
                                 + [1 / (np.pi * b**4 * wa**2)] * (n - 1))
        # The quasi-steady gust w_g / U acts like the pitch angle on the circulatory forces.
        B_gust = np.zeros(N)
        B_gust[:n] = aero.K_a[:, 1] / bw**2
        return DescriptorTerms(E0, E_rho, A0, A_rho_u, A_rho_u2, A_u, B_force, B_gust, n, nl)

    def linear_system(self, U_mps: float, rho_kgm3: float, *, hinge_stiffness: bool = True,
                      aero_scale: float = 1.0, hinge_stiffness_scale: float = 1.0
                      ) -> "LinearSystem":
        """Aeroelastic state space at airspeed ``U_mps`` and density ``rho_kgm3``.

        Parameters
        ----------
        hinge_stiffness : bool
            Include the linear stiffness of the hinge DOF. Leave it out when a nonlinear
            element (freeplay...) supplies the hinge moment.
        aero_scale : float
            Multiplies every aerodynamic term (e.g. a Prandtl-Glauert factor).
        hinge_stiffness_scale : float
            Multiplies the hinge stiffness (the describing-function equivalent stiffness
            ratio psi). The time scale stays the nominal pitch frequency, so 0 is allowed.
        """
        n = self.n_dof
        Ms, Ds, Ks = self.dimensionless_structure(rho_kgm3)
        Ks = Ks.copy()
        Ks[self.hinge_dof, self.hinge_dof] *= hinge_stiffness_scale if hinge_stiffness else 0.0
        aero = section_aero(self.a, self.c)
        V = U_mps / (self.b_m * self.omega_alpha)
        s = aero_scale
        Ma, Da, Ka = s * aero.M_a, s * V * aero.D_a, s * V**2 * aero.K_a
        L = s * V * aero.L_lag
        nl = 2
        N = 2 * n + nl
        E = np.zeros((N, N))
        F = np.zeros((N, N))
        # rows 0..n-1: (Ms - Ma) xi'' = (Da - Ds) xi' + (Ka - Ks) xi + L x
        E[:n, :n] = Ms - Ma
        F[:n, :n] = Da - Ds
        F[:n, n:2 * n] = Ka - Ks
        F[:n, 2 * n:] = L
        E[n:2 * n, n:2 * n] = np.eye(n)
        F[n:2 * n, :n] = np.eye(n)
        # lag rows: x' - Q_a xi'' = V Q_v xi' - V l x
        E[2 * n:, 2 * n:] = np.eye(nl)
        E[2 * n:, :n] = -aero.Q_a
        F[2 * n:, :n] = V * aero.Q_v
        F[2 * n:, 2 * n:] = -V * np.diag(aero.lag_rates)
        A_tau = np.linalg.solve(E, F)
        # Physical state s = T y, y = [xi', xi, x], q = [h, alpha, beta]: h = b xi_h,
        # q_dot = omega_alpha * dq/dtau.
        wa, b = self.omega_alpha, self.b_m
        S = np.ones(n)
        S[0] = b
        T = np.diag(np.concatenate([wa * S, S, np.ones(nl)]))
        Tinv = np.diag(1 / np.diag(T))
        A = wa * T @ A_tau @ Tinv
        # Input: a moment (N·m per span) on each rotational DOF / force (N per span) on h.
        # Dimensionless generalised force = force / (pi rho b^3 wa^2), moment / (pi rho b^4
        # wa^2); dy/dtau = E^-1 [f; 0; 0] -> ds/dt = wa T E^-1 [...].
        scale = np.array([1 / (np.pi * rho_kgm3 * b**3 * wa**2)] +
                         [1 / (np.pi * rho_kgm3 * b**4 * wa**2)] * (n - 1))
        Bf = np.zeros((N, n))
        Bf[:n, :] = np.diag(scale)
        B = wa * T @ np.linalg.solve(E, Bf)
        # Gust: a vertical gust w_g (m/s, up) acts on the circulatory part like an angle of
        # attack w_g / U (quasi-steady); the plunge sign convention (h down) follows alpha.
        Bg = np.zeros((N, 1))
        Bg[:n, 0] = Ka[:, 1] / max(U_mps, 1e-9)
        Bgust = wa * T @ np.linalg.solve(E, Bg)
        return LinearSystem(A=A, B_force=B, B_gust=Bgust[:, 0], n_dof=n, n_aero=nl,
                            U_mps=U_mps, rho_kgm3=rho_kgm3)


@dataclass(frozen=True, eq=False)
class DescriptorTerms:
    """``E s' = A s + B_force f + B_gust w_g``, affine in the flight condition (see
    :meth:`TypicalSection.descriptor_terms`); ``s = [q_dot, q, x_aero]`` in physical
    units, ``f`` per span."""

    E0: np.ndarray
    E_rho: np.ndarray
    A0: np.ndarray
    A_rho_u: np.ndarray
    A_rho_u2: np.ndarray
    A_u: np.ndarray
    B_force: np.ndarray
    B_gust_rho_u: np.ndarray
    n_dof: int
    n_aero: int

    def at(self, U_mps: float, rho_kgm3: float, aero_scale: float = 1.0
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(E, A, B_force, B_gust) at airspeed ``U_mps``, density ``rho_kgm3``."""
        rs = rho_kgm3 * aero_scale
        E = self.E0 + rs * self.E_rho
        A = (self.A0 + rs * U_mps * self.A_rho_u + rs * U_mps**2 * self.A_rho_u2
             + U_mps * self.A_u)
        return E, A, self.B_force.copy(), rs * U_mps * self.B_gust_rho_u


@dataclass(frozen=True, eq=False)
class LinearSystem:
    """``ds/dt = A s + B_force f + B_gust w_g`` with ``s = [q_dot, q, x_aero]``.

    ``f`` holds one generalised force per DOF (N per span on h, N·m per span on angles).
    """

    A: np.ndarray
    B_force: np.ndarray
    B_gust: np.ndarray
    n_dof: int
    n_aero: int
    U_mps: float
    rho_kgm3: float

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    def vel_index(self, dof: int) -> int:
        return dof

    def pos_index(self, dof: int) -> int:
        return self.n_dof + dof


def conner1997(span_m: float = 1.0, **changes) -> TypicalSection:
    """The Conner, Tang, Dowell & Virgin (1997) section, linear part (freeplay is added as an
    element at the flap hinge). Values from ``shared/notes/conner1997.md``."""
    sec = TypicalSection(
        b_m=0.127, a=-0.5, c=0.5, mass_kgpm=1.5666, mass_ratio_total=3.39298 / 1.5666,
        x_alpha=0.4340, r_alpha=0.7321, omega_h=42.5352, omega_alpha=52.6506,
        zeta_h=0.0113, zeta_alpha=0.01626, x_beta=0.02, r_beta=0.1140,
        omega_beta=109.3093, zeta_beta=0.0115, span_m=span_m,
    )
    return replace(sec, **changes) if changes else sec


@dataclass(frozen=True)
class SingleDof:
    """One rotational DOF ``theta`` without aerodynamics: a surface on a test rig (the Iron
    Bird of seed 000), or the textbook freeplay oscillator.

    Parameters
    ----------
    inertia : float
        kg·m^2.
    stiffness : float
        N·m/rad (left out when an element models the load path).
    damping : float
        N·m·s/rad.
    """

    inertia: float
    stiffness: float
    damping: float = 0.0
    span_m: float = 1.0

    n_dof = 1
    hinge_dof = 0
    dof_names = ("theta",)

    def linear_system(self, U_mps: float = 0.0, rho_kgm3: float = 0.0, *,
                      hinge_stiffness: bool = True, aero_scale: float = 1.0,
                      hinge_stiffness_scale: float = 1.0) -> LinearSystem:
        k = self.stiffness * hinge_stiffness_scale if hinge_stiffness else 0.0
        J = self.inertia
        A = np.array([[-self.damping / J, -k / J], [1.0, 0.0]])
        B = np.array([[1.0 / J], [0.0]])
        return LinearSystem(A=A, B_force=B, B_gust=np.zeros(2), n_dof=1, n_aero=0,
                            U_mps=U_mps, rho_kgm3=rho_kgm3)

    def hinge_stiffness_nm_per_rad(self) -> float:
        return self.stiffness
