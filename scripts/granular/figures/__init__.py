"""The data behind each figure, and the matplotlib drawing of it.

Each ``figN_data(...)`` takes opened scene/theory datasets (:func:`open_all`) and returns an
``xarray.Dataset`` of exactly the plotted series (written as a sidecar netCDF next to the figure
and tested); ``plot_figN(data)`` draws it and :func:`save` writes both. No snakemake import and no
theory import (Figs. 5, 6 take the model's flux function as an argument), so a figure's code
fingerprint does not follow the theory. One module per figure (``fig1`` ... ``fig6``,
``validity``) and ``common`` (shared helpers); every name is re-exported here.
"""
from .common import (OFF_SCALE_MARKERS, PHYS_NUMBERS, T_UNITS, axis_limits, finish, mark_off_scale,  # noqa: F401
                     open_all, save, save_outputs, scene_name, squeeze_theory, theory_at, variant_series,
                     _theta_asymptote)
from .fig1 import fig1_data, plot_fig1, valid_bins  # noqa: F401
from .fig2 import fig2_data, fit_gaussian, layer_temperature, plot_fig2, _gauss  # noqa: F401
from .fig3 import fig3_data, plot_fig3  # noqa: F401
from .fig4 import fig4_data, fig4_limits, plot_fig4  # noqa: F401
from .fig5 import FIG5_MAX_ERR, FLUXES, fig5_data, flux_ratios, plot_fig5  # noqa: F401
from .fig6 import (FIG6_DEV_CAP, ablation_steps, fig6_data, plot_fig6, temperature_deviations,  # noqa: F401
                   _step_label)
from .validity import (KNUDSEN_PP_PER_PLATE, VALIDITY_DIMS, VALIDITY_MODELS, plot_validity,  # noqa: F401
                       validity_data)
