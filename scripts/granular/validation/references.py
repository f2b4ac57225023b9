"""Closed-form hard-sphere references: Carnahan-Starling (contact value, compressibility, excess
chemical potential) and the Enskog collision rate, in reduced units (sigma = m = 1)."""
from __future__ import annotations

import math

import numpy as np


def chi_cs(phi):
    """Carnahan-Starling contact value of the pair distribution, (1 - phi/2)/(1 - phi)^3."""
    phi = np.asarray(phi, dtype=float)
    return (1.0 - 0.5 * phi) / (1.0 - phi) ** 3


def z_cs(phi):
    """Carnahan-Starling compressibility factor PV/(NT) = (1 + phi + phi^2 - phi^3)/(1 - phi)^3."""
    phi = np.asarray(phi, dtype=float)
    return (1.0 + phi + phi ** 2 - phi ** 3) / (1.0 - phi) ** 3


def mu_ex_cs(phi):
    """Carnahan-Starling excess chemical potential beta mu_ex = (8 phi - 9 phi^2 + 3 phi^3)/(1-phi)^3."""
    phi = np.asarray(phi, dtype=float)
    return (8.0 * phi - 9.0 * phi ** 2 + 3.0 * phi ** 3) / (1.0 - phi) ** 3


def number_density(phi, sigma=1.0):
    return 6.0 * np.asarray(phi, dtype=float) / (math.pi * sigma ** 3)


def enskog_rate(phi, T=1.0, sigma=1.0, m=1.0, chi=None):
    """Enskog collision frequency per particle, 4 sqrt(pi) n sigma^2 chi sqrt(T/m) (chi: CS default)."""
    chi = chi_cs(phi) if chi is None else chi
    return 4.0 * math.sqrt(math.pi) * number_density(phi, sigma) * sigma ** 2 * chi * np.sqrt(T / m)
