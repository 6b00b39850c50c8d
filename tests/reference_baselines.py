"""The baselines of spec §15 written from the spec with NumPy alone, for tests of ``fuzzyhinf`` (not from its code).

Each closed loop is a plain Python right-hand side of the whole state and the classical RK4 of
spec §1 (the four stages at t, t + h/2, t + h/2, t + h), case A (no disturbance, noise or actuator
block), a step reference y_d with y_d' = ... = 0:

- :func:`pid_trolley_matrices`: the PID on the trolley is an affine LTI loop ``z' = A z + b`` in
  ``z = (x1, x2, x_I, x_D, u)`` (spec §10 trolley, §15.1 with m = 1: ``u' = (u_c − u)/T_r``);
  :func:`rk4_affine` steps it with matrices only.
- :func:`pid_pendulum_rhs`: the PID on the pendulum (m = 0, ``u = u_c``), with the optional
  back-calculation anti-windup of §15.1.
- :func:`smc_trolley_rhs`: the sliding-mode controller on the trolley with its model-form observer
  and a nominal model that may differ from the plant (§15.2).
- :func:`rk4_polynomial`: ``R(Z) = I + Z + Z²/2 + Z³/6 + Z⁴/24``, for fl's
  ``e_{k+1} = R(dt·A1) e_k`` (§15.3).
"""
import math

import numpy as np


def rk4(rhs, z0, h, steps):
    """The states ``z_0 .. z_steps`` of the classical RK4 with step h (rhs(t, z))."""
    z = np.asarray(z0, float)
    out = [z]
    for k in range(steps):
        t = k * h
        k1 = rhs(t, z)
        k2 = rhs(t + h / 2, z + h / 2 * k1)
        k3 = rhs(t + h / 2, z + h / 2 * k2)
        k4 = rhs(t + h, z + h * k3)
        z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(z)
    return np.array(out)


def pid_trolley_matrices(m, k, f, kp, ki, kd, tf, tr, yd):
    """``(A, b)`` of the trolley under the PID, ``z = (x1, x2, x_I, x_D, u)``, y_m = x1 (case A).

    ``x2' = −(k/m) x1 − (f/m) x2 + (k/m) u + (f/m) u'``; ``e_y = y_d − x1``; ``x_I' = e_y``;
    ``x_D' = (e_y − x_D)/T_f``; ``u_c = K_P e_y + K_I x_I + K_D (e_y − x_D)/T_f``; ``u' = (u_c − u)/T_r``.
    """
    # e_y = yd − x1 = c_e·z + yd
    ce = np.array([-1.0, 0, 0, 0, 0])
    e_I, e_D, e_u = np.eye(5)[2], np.eye(5)[3], np.eye(5)[4]
    # u_c = uc_z·z + uc_0
    uc_z = kp * ce + ki * e_I + kd * (ce - e_D) / tf
    uc_0 = kp * yd + kd * yd / tf
    du_z = (uc_z - e_u) / tr
    du_0 = uc_0 / tr
    A = np.zeros((5, 5))
    b = np.zeros(5)
    A[0, 1] = 1.0
    A[1] = np.array([-k / m, -f / m, 0, 0, k / m]) + (f / m) * du_z
    b[1] = (f / m) * du_0
    A[2], b[2] = ce, yd
    A[3], b[3] = (ce - e_D) / tf, yd / tf
    A[4], b[4] = du_z, du_0
    return A, b


def rk4_affine(A, b, z0, h, steps):
    """RK4 of ``z' = A z + b`` with matrices (the same four stages as :func:`rk4`)."""
    return rk4(lambda t, z: A @ z + b, z0, h, steps)


def pid_pendulum_rhs(a, b, c0, c1, kp, ki, kd, tf, yd, anti_windup=None):
    """``rhs(t, z)`` of the pendulum (spec §10.4) under the PID, ``z = (x1, x2, x_I, x_D)``, m = 0.

    ``anti_windup = (u_min, u_max, T_t)``: ``x_I' = e_y + (sat(u) − u)/(K_I T_t)``.
    """
    def rhs(t, z):
        x1, x2, xi, xd = z
        e = yd - x1
        u = kp * e + ki * xi + kd * (e - xd) / tf
        dxi = e
        if anti_windup is not None:
            lo, hi, tt = anti_windup
            dxi = e + (min(max(u, lo), hi) - u) / (ki * tt)
        dx2 = -a * math.sin(x1) - b * x2 + (c0 + c1 * math.cos(x1)) * u
        return np.array([x2, dx2, dxi, (e - xd) / tf])
    return rhs


def pid_pendulum_control(z, kp, ki, kd, tf, yd):
    """``u = u_c`` at the state ``z = (x1, x2, x_I, x_D)``."""
    e = yd - z[0]
    return kp * e + ki * z[2] + kd * (e - z[3]) / tf


def smc_trolley_rhs(plant, nominal, c1, K0, kl, ks, phi, yd):
    """``rhs(t, z)`` of the trolley under the sliding-mode controller, ``z = (x1, x2, x̂1, x̂2, u)``.

    ``plant``, ``nominal``: ``(m, k, f)`` of the plant and of the nominal model f0, g0 (spec §15.2).
    ``ê = (y_d − x̂1, −x̂2)``, ``ẽ1 = x̂1 − y``, ``s = c1 ê1 + ê2``,
    ``v = (−f0 + c1 ê2 + (c1 K0_1 + K0_2) ẽ1 + k_l s + k_s sat(s/φ)) / g0``,
    ``x̂' = (x̂2, f0 + g0 v) − K0 ẽ1``, ``u' = v``.
    """
    m, k, f = plant
    m0, k0, f0n = nominal

    def control(z):
        x1, x2, xh1, xh2, u = z
        e1, e2, et1 = yd - xh1, -xh2, xh1 - x1
        fn = -(k0 / m0) * xh1 - (f0n / m0) * xh2 + (k0 / m0) * u
        gn = f0n / m0
        s = c1 * e1 + e2
        v = (-fn + c1 * e2 + (c1 * K0[0] + K0[1]) * et1 + kl * s + ks * min(max(s / phi, -1.0), 1.0)) / gn
        return v, fn, gn, et1

    def rhs(t, z):
        x1, x2, xh1, xh2, u = z
        v, fn, gn, et1 = control(z)
        dx2 = -(k / m) * x1 - (f / m) * x2 + (k / m) * u + (f / m) * v
        return np.array([x2, dx2, xh2 - K0[0] * et1, fn + gn * v - K0[1] * et1, v])
    rhs.control = control
    return rhs


def rk4_polynomial(Z):
    """``R(Z) = I + Z + Z²/2 + Z³/6 + Z⁴/24``: one classical RK4 step of ``e' = A e`` is ``R(h A)``."""
    eye = np.eye(Z.shape[0])
    Z2 = Z @ Z
    return eye + Z + Z2 / 2 + Z2 @ Z / 6 + Z2 @ Z2 / 24


def companion(K):
    """``A1 = A0 − B Kᵀ`` for ``K = (k_n, ..., k_1)``."""
    n = len(K)
    A = np.eye(n, k=1)
    A[-1, :] -= np.asarray(K, float)
    return A
