"""The model's energy fluxes at given temperatures: Q_z, Q_pp, Q_w, Q_in of eqs. (8), (10), (12),
(13), all four at once (:func:`fluxes`, any model) and the collision ingredients behind them."""
from __future__ import annotations

import math

import numpy as np

from .common import G_DEFAULT, _model_args, qin_factor
from .integrals import F, G
from .plate import gamma_of, plate_speed, psi


def _pp_prefactor(N, r_p, L, g):
    return (N * r_p / L) ** 2 * g * math.sqrt(math.pi)


def Q_z(T_xy, T_z, N, r_p, L, e_p, g=G_DEFAULT):
    """Eq. (8): (1 + e_p) (N r_p / L)^2 g sqrt(pi T_z) F(T_xy / T_z)."""
    return (1 + e_p) * _pp_prefactor(N, r_p, L, g) * np.sqrt(T_z) * F(np.asarray(T_xy) / T_z, e_p)


def Q_pp(T_xy, T_z, N, r_p, L, e_p, g=G_DEFAULT):
    """Eq. (10): (1 - e_p^2) (N r_p / L)^2 g sqrt(pi T_z) G(T_xy / T_z)."""
    return (1 - e_p**2) * _pp_prefactor(N, r_p, L, g) * np.sqrt(T_z) * G(np.asarray(T_xy) / T_z)


def Q_w(T_xy, N, L, e_w):
    """Eq. (12): 4 (1 - e_w^2) N T_xy^{3/2} / (L sqrt(2 pi))."""
    return 4.0 * (1 - e_w**2) * N * np.asarray(T_xy, dtype=float) ** 1.5 / (L * math.sqrt(2 * math.pi))


def Q_in(T_z, N, drive, a, f, g=G_DEFAULT, psi_model="exact", qin_model="paper"):
    """Eq. (13): 2 N g u^2 psi(gamma) / sqrt(pi T_z) (times sqrt(2) for qin_model='kinetic')."""
    u = plate_speed(drive, a, f)
    return (qin_factor(qin_model) * 2.0 * N * g * u**2 * psi(gamma_of(T_z, u), drive, psi_model)
            / np.sqrt(math.pi * np.asarray(T_z)))


def fluxes(T_xy, T_z, N, r_p, L, e_p, e_w, drive, a, f, g=G_DEFAULT, psi_model="exact", qin_model="paper",
           model="paper", corrections=None):
    """All four fluxes (dict) at given temperatures; model/corrections as in :func:`solve`."""
    if model != "paper" or corrections:
        qm, cs = _model_args(model, qin_model, corrections)
        if cs is not None:
            from .. import corrections as corrected_model
            return corrected_model.fluxes(T_xy, T_z, N, r_p, L, e_p, e_w, drive, a, f, g, psi_model, cs)
        qin_model = qm
    return {"Q_in": Q_in(T_z, N, drive, a, f, g, psi_model, qin_model), "Q_pp": Q_pp(T_xy, T_z, N, r_p, L, e_p, g),
            "Q_w": Q_w(T_xy, N, L, e_w), "Q_z": Q_z(T_xy, T_z, N, r_p, L, e_p, g)}


def ingredients(T_xy, T_z, N, r_p, L, e_p, e_w, drive, a, f, g=G_DEFAULT, psi_model="exact", qin_model="paper",
                model="paper", corrections=None):
    """Model collision rates [s-1] and means per collision at given temperatures (dict: nu_plate,
    dE_plate [J], dp_plate [kg m s-1], nu_wall, dE_wall [J], nu_pp; m = 1 kg), see granular.corrections."""
    from .. import corrections as corrected_model
    qm, cs = _model_args(model, qin_model, corrections)
    return corrected_model.ingredients(float(T_xy), float(T_z), N, r_p, L, e_p, e_w, drive, a, f, g, psi_model,
                                       cs if cs is not None else (), qin_model=qm)
