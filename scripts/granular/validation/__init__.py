"""Validation of the event-driven engine against exact hard-sphere results.

Library code (no snakemake import). Each ``scene_*`` function takes its section of the
``validation:`` config, drives :func:`granular.run.make_state` and
:func:`granular.run.advance_samples` directly, and returns an ``xarray.Dataset`` holding the
measured series, the exact curve it is compared with, and a table of checks along the dim
``check`` (see :func:`check`). ``scripts/validate.py`` writes one file per scene
(``results/validation/<scene>.nc``); ``scripts/plot_validation.py`` draws them and writes
``VALIDATION.md`` from the stored checks.

Modules (each scene's module docstring states its exact reference):

- ``common``        the check model (from granular.checks), plate-contact health, periodic set-up
- ``references``    Carnahan-Starling and Enskog closed forms
- ``significance``  statistical tests against a reference (KS, chi^2, max-t, Hotelling, slopes)
- ``elastic``       periodic elastic gas vs Maxwell-Boltzmann, Enskog-CS rate and CS pressure
- ``haff``          homogeneous cooling vs Haff's law
- ``gravity``       elastic gas on a static bottom vs the exact equilibrium profiles
- ``plate``         one ball on a sine plate vs the exact (mpmath) impact map
- ``speed``         collisions per CPU second of the periodic gas (also scripts/bench_engine.py)
- ``report``        VALIDATION.md and the four-panel figure

Every public name of those modules is importable from ``granular.validation`` itself.
"""
from .common import (NO_DIAG, OPS, RESOLVE_FRACTION, check, checks_dataset, engine_plate_health,
                     periodic_physics, plate_contact_checks, read_checks, status)
from .elastic import elastic_gas, scene_elastic
from .gravity import gravity_checks, gravity_run, microcanonical_T, scene_gravity
from .haff import (flow_energy_ratio, haff_checks, haff_deviations, haff_run, haff_T, haff_T_per_collision,
                   scene_haff, sonine_a2)
from .plate import (engine_impacts, exact_impacts, growth_factor, hyperbolic_eigenvalue, plate_compare,
                    plate_compare_checks, plate_fixed_point, plate_period1, scene_plate)
from .references import chi_cs, enskog_rate, mu_ex_cs, number_density, z_cs
from .report import plot_validation, validation_markdown
from .significance import (energy_drift, hotelling, isothermal_chi2, isotropy_test, ks_normal, layer_groups,
                           log_slope, max_t_test, profile_test)
from .speed import loop_rates, periodic, scene_speed

SCENES = {"elastic": scene_elastic, "haff": scene_haff, "gravity": scene_gravity, "plate": scene_plate}

__all__ = [
    "NO_DIAG", "OPS", "RESOLVE_FRACTION", "SCENES", "check", "checks_dataset", "chi_cs", "elastic_gas",
    "energy_drift", "engine_impacts", "engine_plate_health", "enskog_rate", "exact_impacts",
    "flow_energy_ratio", "gravity_checks", "gravity_run", "growth_factor", "haff_T", "haff_T_per_collision",
    "haff_checks", "haff_deviations", "haff_run", "hotelling", "hyperbolic_eigenvalue", "isothermal_chi2",
    "isotropy_test", "ks_normal", "layer_groups", "log_slope", "loop_rates", "max_t_test",
    "microcanonical_T", "mu_ex_cs", "number_density", "periodic", "periodic_physics", "plate_compare",
    "plate_compare_checks", "plate_contact_checks", "plate_fixed_point", "plate_period1", "plot_validation",
    "profile_test", "read_checks", "scene_elastic", "scene_gravity", "scene_haff", "scene_plate",
    "scene_speed", "sonine_a2", "status", "validation_markdown", "z_cs",
]
