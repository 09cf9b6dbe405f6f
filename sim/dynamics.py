"""The MULLAYA 6-DOF equations of motion as a pure right-hand side (Prestero 2001 form).

Symbols (Fossen's notation, used throughout ``sim``):

* ``eta = [x, y, z, phi, theta, psi]``: position in NED (m, z positive down) and Euler angles
  roll, pitch, yaw (rad, zyx convention).
* ``nu_r = [u, v, w, p, q, r]``: body-frame velocity relative to the water (m/s, rad/s). With an
  irrotational ocean current ``v_c`` (NED, m/s) the velocity over ground is ``nu_r + R^T v_c``
  (Fossen 2011, property 8.1: the rigid-body terms may use relative velocity when the current is
  constant and irrotational, so one state vector serves both).
* ``tau``: the generalised force [X, Y, Z, K, M, N] (N, N m) from hydrodynamics, restoring forces
  and actuators, with ``M nu_r_dot = tau`` (added-mass cross terms are among the coefficients,
  so no separate C_A(nu) matrix is added).

The state vector of the integrator is ``x = nu_r + eta`` (12 floats). The right-hand side is
written with plain floats because for a 12-state ODE that is several times faster than small
numpy arrays, and the plant's speed target is 500x real time.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from sim.environment import submerged_fraction
from sim.params import VehicleParams

Rhs = Callable[[Sequence[float], float, float, float, float, Sequence[float]], list[float]]
"""f(x, thrust_N, prop_torque_Nm, rudder_rad, elevator_rad, current_ned_m_s) -> dx/dt."""


def make_rhs(params: VehicleParams) -> Rhs:
    """Bind the parameter table into a fast, pure right-hand side ``dx/dt = f(x, inputs)``.

    The returned function never mutates its arguments. Inputs: the propeller thrust T (N,
    forward) and its reaction torque (N m), the rudder and elevator angles (rad, conventions
    of :mod:`firmware_iface.messages`), and the current in NED (m/s).
    """
    c = params.coefficient
    m = params.mass
    W = params["rigid_body.weight"]
    B = params["rigid_body.buoyancy"]
    xg, yg, zg = params["rigid_body.xg"], params["rigid_body.yg"], params["rigid_body.zg"]
    Ixx, Iyy, Izz = params["rigid_body.Ixx"], params["rigid_body.Iyy"], params["rigid_body.Izz"]
    radius = params["rigid_body.hull_radius"]
    surf_damp = params["surface.heave_damping"]
    Minv = tuple(tuple(float(v) for v in row) for row in np.linalg.inv(params.mass_matrix()))

    Xuu, Xu = c("Xuu"), c("Xu")
    Xwq_m, Xqq_mxg, Xvr_m, Xrr_mxg = c("Xwq") - m, c("Xqq") + m * xg, c("Xvr") + m, c("Xrr") + m * xg
    Yvv, Yrr, Yuv, Yv = c("Yvv"), c("Yrr"), c("Yuv"), c("Yv")
    Ywp_m, Yur_m, Ypq_mxg, Yuudr = c("Ywp") + m, c("Yur") - m, c("Ypq") - m * xg, c("Yuudr")
    Zww, Zqq, Zuw, Zw = c("Zww"), c("Zqq"), c("Zuw"), c("Zw")
    Zuq_m, Zvp_m, Zrp_mxg, Zuuds = c("Zuq") + m, c("Zvp") - m, c("Zrp") - m * xg, c("Zuuds")
    Kpp, Kp = c("Kpp"), c("Kp")
    Mww, Mqq, Mq = c("Mww"), c("Mqq"), c("Mq")
    Mrp_I, Muq_mxg, Muw, Mvp_mxg, Muuds = c("Mrp") - (Ixx - Izz), c("Muq") - m * xg, c("Muw"), c("Mvp") + m * xg, c("Muuds")
    Nvv, Nrr, Nuv, Nr = c("Nvv"), c("Nrr"), c("Nuv"), c("Nr")
    Npq_I, Nwp_mxg, Nur_mxg, Nuudr = c("Npq") - (Iyy - Ixx), c("Nwp") + m * xg, c("Nur") - m * xg, c("Nuudr")
    mzg, myg = m * zg, m * yg
    Wzg, Wyg, Wxg = W * zg, W * yg, W * xg
    sin, cos, tan = math.sin, math.cos, math.tan

    def rhs(
        x: Sequence[float],
        thrust: float,
        prop_torque: float,
        rudder: float,
        elevator: float,
        current: Sequence[float],
    ) -> list[float]:
        u, v, w, p, q, r, _n, _e, z, phi, theta, psi = x
        sph, cph = sin(phi), cos(phi)
        sth, cth = sin(theta), cos(theta)
        sps, cps = sin(psi), cos(psi)

        # Free surface: buoyancy falls with the emerged part of the hull section, and a heave
        # damper stands in for wave-making while the hull breaks the surface.
        frac = submerged_fraction(z, radius)
        WmB = W - B * frac
        uu = u * u

        X = (-WmB * sth + Xuu * u * abs(u) + Xu * u + Xwq_m * w * q + Xqq_mxg * q * q
             + Xvr_m * v * r + Xrr_mxg * r * r - myg * p * q - mzg * p * r + thrust)
        Y = (WmB * cth * sph + Yvv * v * abs(v) + Yv * v + Yrr * r * abs(r) + Yuv * u * v
             + Ywp_m * w * p + Yur_m * u * r - mzg * q * r + Ypq_mxg * p * q + Yuudr * uu * rudder)
        Z = (WmB * cth * cph + Zww * w * abs(w) + Zw * w + Zqq * q * abs(q) + Zuw * u * w
             + Zuq_m * u * q + Zvp_m * v * p + mzg * (p * p + q * q) + Zrp_mxg * r * p + Zuuds * uu * elevator)
        if frac < 1.0:
            wz = -sth * u + cth * sph * v + cth * cph * w  # vertical speed in NED
            Z -= surf_damp * min(1.0, (1.0 - frac) * 20.0) * wz * cth * cph
        K = (Wyg * cth * cph - Wzg * cth * sph + Kpp * p * abs(p) + Kp * p - (Izz - Iyy) * q * r
             - mzg * w * p + mzg * u * r + prop_torque)
        M = (-Wzg * sth - Wxg * cth * cph + Mww * w * abs(w) + Mqq * q * abs(q) + Mq * q + Mrp_I * r * p
             + mzg * v * r - mzg * w * q + Muq_mxg * u * q + Muw * u * w + Mvp_mxg * v * p + Muuds * uu * elevator)
        N = (Wxg * cth * sph + Wyg * sth + Nvv * v * abs(v) + Nrr * r * abs(r) + Nr * r + Nuv * u * v
             + Npq_I * p * q + Nwp_mxg * w * p + Nur_mxg * u * r + Nuudr * uu * rudder)
        acc = [
            row[0] * X + row[1] * Y + row[2] * Z + row[3] * K + row[4] * M + row[5] * N for row in Minv
        ]

        # Kinematics eta_dot = J(eta) nu, with the current added in NED.
        cpcth, spcth = cps * cth, sps * cth
        return [
            acc[0], acc[1], acc[2], acc[3], acc[4], acc[5],
            cpcth * u + (cps * sth * sph - sps * cph) * v + (cps * sth * cph + sps * sph) * w + current[0],
            spcth * u + (sps * sth * sph + cps * cph) * v + (sps * sth * cph - cps * sph) * w + current[1],
            -sth * u + cth * sph * v + cth * cph * w + current[2],
            p + (q * sph + r * cph) * tan(theta),
            q * cph - r * sph,
            (q * sph + r * cph) / cth,
        ]

    return rhs


def rotation_body_to_ned(phi: float, theta: float, psi: float) -> np.ndarray:
    """R(Theta), the 3x3 rotation taking body-frame vectors to NED (zyx Euler angles, rad)."""
    sph, cph = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    sps, cps = math.sin(psi), math.cos(psi)
    return np.array(
        [
            [cps * cth, cps * sth * sph - sps * cph, cps * sth * cph + sps * sph],
            [sps * cth, sps * sth * sph + cps * cph, sps * sth * cph - cps * sph],
            [-sth, cth * sph, cth * cph],
        ]
    )


def kinetic_energy(params: VehicleParams, nu_r: Sequence[float]) -> float:
    """Kinetic energy 1/2 nu^T M nu of the hull and its added mass, J (M symmetrised)."""
    M = params.mass_matrix()
    nu = np.asarray(nu_r, dtype=float)
    return 0.5 * float(nu @ (0.5 * (M + M.T)) @ nu)
