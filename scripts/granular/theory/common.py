"""Names shared by the model's modules: drives, defaults, the plate-flux factor, the model
selection (paper | kinetic | corrected), the error type and two numeric helpers."""
from __future__ import annotations

import math

import numpy as np

from ..params import DRIVES as BOX_DRIVES  # the parameters' names, units, defaults
from ..params import (
    SPECS,
    ParameterError,  # the project's common input-error type (names the parameter)
)

G_DEFAULT = SPECS["g"].default
DRIVES = tuple(d for d in BOX_DRIVES if d != "static")  # the model needs a moving plate
PSI_MODELS = ("exact", "unity")
KINETIC_QIN_FACTOR = math.sqrt(2.0)  # Q_in(kinetic flux n0 sqrt(T/2pi)) / Q_in(eq. 13)
QIN_MODELS = ("paper", "kinetic")   # eq. (13) as printed | times KINETIC_QIN_FACTOR (not the default)


def qin_factor(qin_model):
    """1 for eq. (13) as printed ('paper'), sqrt(2) for the kinetic plate flux ('kinetic')."""
    if qin_model not in QIN_MODELS:
        raise ParameterError("qin_model", f"unknown qin_model {qin_model!r}; choose one of {QIN_MODELS}")
    return 1.0 if qin_model == "paper" else KINETIC_QIN_FACTOR


class TheoryError(ValueError):
    """The model has no (stationary) solution for the given parameters, or a solve failed."""


def _horner(coef, a):
    if np.ndim(a) == 0:   # the same operations in Python floats: ~10x faster than on 0-d arrays
        x, out = float(a), 0.0
        for cf in coef[::-1].tolist():
            out = out * x + cf
        return np.float64(out)
    out = np.zeros_like(a)
    for cf in coef[::-1]:
        out = out * a + cf
    return out


def _mp():
    import mpmath
    return mpmath


def _model_args(model, qin_model, corrections):
    """(qin_model, corrections or None) for model 'paper' | 'kinetic' | 'corrected' (granular.corrections)."""
    from .. import corrections as corrected_model
    if model not in corrected_model.MODELS:
        raise ParameterError("model", f"unknown model {model!r}; choose one of {corrected_model.MODELS}")
    qin_factor(qin_model)
    if model == "kinetic":
        return "kinetic", None
    if model == "paper":
        if corrections:
            raise ParameterError("corrections", "corrections need model='corrected'")
        return qin_model, None
    if qin_model != "paper":
        raise ParameterError("qin_model", "model='corrected' sets the plate flux itself (correction kinetic_flux)")
    return "paper", corrected_model.check_corrections(corrections)
