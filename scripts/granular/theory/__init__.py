"""Analytic model of van der Meer & Reimann, "Temperature Anisotropy in a Driven Granular Gas".

Units SI with m = k = 1 (T in m^2/s^2, energy fluxes in W for m = 1 kg); equation numbers are the
paper's. Use it as ``from granular import theory``:

* ``theory.solve(N, r_p, L, e_p, e_w, drive, a, f, model="paper")`` -> :class:`TheoryResult`
  (T_xy, T_z, theta, gamma, psi, the four fluxes, residual); ``model`` is 'paper' (eqs. as
  printed, the default), 'kinetic' (eq. 13 x sqrt 2) or 'corrected' (:data:`CORRECTIONS`,
  granular.corrections);
* ``theory.fluxes(T_xy, T_z, ...)`` / ``theory.ingredients(...)``: the fluxes and collision rates at
  given temperatures; ``theory.theta_elastic(e_p)``: eq. (11);
* ``theory.theory_grid(N=[...], ...)``: the ``theory`` rule's dataset (written by ``io.write_netcdf``);
* ``theory.match_frequency``: the frequency matching of Fig. 3.

The modules, one job each: ``integrals`` (F, G of eqs. 8, 10 and their references), ``plate``
(psi(gamma) and the ballistic plate model), ``energy_fluxes`` (eqs. 8, 10, 12, 13), ``solver``
(eqs. 4, 5, 11), ``grid`` (the dataset), ``common`` (shared names). Every name is re-exported
here. Derivations (F, G in closed form, eq. 11 divided by 1 - e_p, the plate model behind
footnote [f3] and its normalisation): MODEL.md, "The paper's model as implemented".
"""
from ..params import ParameterError  # noqa: F401  (the project's common input-error type)
from .common import (DRIVES, G_DEFAULT, KINETIC_QIN_FACTOR, PSI_MODELS, QIN_MODELS, TheoryError,  # noqa: F401
                     _horner, _model_args, _mp, qin_factor)
from .integrals import (F, F_closed_explicit, FG_adaptive_1d, FG_adaptive_2d, FG_gauss_laguerre,  # noqa: F401
                        FG_gauss_legendre, FG_mp, FG_mp_quad, G, G_closed_explicit, eq11_parts,
                        mc_collision_fluxes, _AL, _ASER, _BE, _HH, _NSER, _gl_rules, _integrands_st, _lam,
                        _parts, _series_coefficients, _theta_array)
from .plate import (GAMMA_SERIES_TRI, WAVEFORMS, eta_ballistic, gamma_of, plate_flux_integrals,  # noqa: F401
                    plate_speed, psi, psi_ballistic, psi_from_eta_tri_exact, psi_sine, psi_triangle,
                    psi_triangle_minus_one, psi_triangle_mp, _ETA_TRI, _GAMMA_ERFC_TRI, _MAX_HITS,
                    _PSI_FLUX_NORM, _SIG_HITS, _Sine, _TRI_SER, _TRI_SER_FRAC, _Triangle, _Waveform,
                    _eta_moments_tri, _eta_table, _next_hit, _psi_tri_closed, _psi_tri_series,
                    _trajectories, _tri_series_coefficients)
from .energy_fluxes import Q_in, Q_pp, Q_w, Q_z, fluxes, ingredients, _pp_prefactor  # noqa: F401
from .solver import (PSI_MAX, TheoryResult, delta_elastic, eq11_residual, match_frequency, solve,  # noqa: F401
                     theta_asymptote, theta_elastic, validate, _check_unit, _delta11_scalar, _gamma_from_F,
                     _solve_paper, _theta11_scalar)
from .grid import GRID_PARAMS, KINETIC_NAMES, VARIANT_NAMES, theory_grid, _ATTRS  # noqa: F401

# last: granular.corrections imports this package and reads its names (e.g. G_DEFAULT) at import
from ..corrections import CORRECTIONS, MODELS  # noqa: F401
