"""Fig. 6 (beyond the paper): the ablation of the corrected model (flux ratios after each correction
is added) and the models' T_xy, T_z deviations from the MD."""
from __future__ import annotations

import numpy as np

from .common import at_N, axis_limits, finish, mark_off_scale, squeeze_theory, variant_series
from .fig5 import FIG5_MAX_ERR, FLUXES, flux_ratios


def ablation_steps(corrections):
    """[(step name, fluxes kwargs)]: the printed model, then each correction added in turn
    (``corrections`` in ablation order, e.g. granular.theory.CORRECTIONS)."""
    # the names follow corrections.ablation_names, not imported: that would make every figure
    # rule's fingerprint depend on the theory (tests/test_fingerprint.py)
    names = list(corrections)
    return [("paper", {"model": "paper"})] + [("paper+" + "+".join(names[:k + 1]),
                                               {"model": "corrected", "corrections": names[:k + 1]})
                                              for k in range(len(names))]


def temperature_deviations(scene, theory, models=("paper", "kinetic", "corrected")):
    """model / MD - 1 for T_xy and T_z at the scene's N, per model: {model: {T_xy: (dev, err), ...}}.

    Models come from the theory variants (``T_xy_variant``); without them, 'paper' is ``T_xy`` and
    'kinetic' ``T_xy_kinetic``. The error is the MD's standard error propagated (the theory is exact)."""
    th = squeeze_theory(theory, keep=("N",))
    N = scene["N"].values
    out = {}
    for m in models:
        series = variant_series(th, m)
        if series is None:
            sfx = {"paper": "", "kinetic": "_kinetic"}.get(m)
            if sfx is None or f"T_z{sfx}" not in th:
                continue
            series = {v: th[f"{v}{sfx}"].values for v in ("T_xy", "T_z")}
        out[m] = {}
        for v in ("T_xy", "T_z"):
            md, err = scene[f"{v}_mean"].values, scene[f"{v}_mean_err"].values
            model = at_N(th["N"].values, series[v], N)
            out[m][v] = (model / md - 1.0, model / md * err / md)
    return out


def fig6_data(scene, theory, fluxes_fn, corrections):
    """MD flux / model flux (at the measured temperatures) for each ablation step, vs N, and the
    models' T_xy, T_z deviations from the MD. ``fluxes_fn`` is granular.theory.fluxes (with
    ``model=`` and ``corrections=``), ``corrections`` granular.theory.CORRECTIONS."""
    import functools

    import xarray as xr
    sc = scene.isel(N=np.flatnonzero(scene["has_run"].values.astype(bool))) if "has_run" in scene else scene
    steps = ablation_steps(corrections)
    out = xr.Dataset(coords={"N": sc["N"].values, "step": [n for n, _ in steps]})
    ratios = {q: np.full((len(steps), sc.sizes["N"]), np.nan) for q in FLUXES}
    errs = {q: np.full((len(steps), sc.sizes["N"]), np.nan) for q in FLUXES}
    for i, (_, kw) in enumerate(steps):
        for j, row in enumerate(flux_ratios(sc, functools.partial(fluxes_fn, **kw), "N")):
            for q in FLUXES:
                ratios[q][i, j], errs[q][i, j] = row[q], row[q + "_err"]
    for q in FLUXES:
        out[f"{q}_ratio"] = (("step", "N"), ratios[q])
        out[f"{q}_ratio_err"] = (("step", "N"), errs[q])
    desc = dict(corrections)
    out["step_added"] = ("step", ["(as printed)"] + [desc[n] for n in list(corrections)])
    dev = temperature_deviations(sc, theory)
    if dev:
        out = out.assign_coords(model=list(dev))
        for v in ("T_xy", "T_z"):
            out[f"{v}_dev"] = (("model", "N"), np.array([dev[m][v][0] for m in dev]))
            out[f"{v}_dev_err"] = (("model", "N"), np.array([dev[m][v][1] for m in dev]))
    return finish(out, "fig6")


FIG6_DEV_CAP = 40.0  # per cent: larger T deviations are drawn as arrows at the edge


def _step_label(step):
    return "printed" if step == "paper" else "+" + step.rsplit("+", 1)[1]


def plot_fig6(d):
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 3, figsize=(9.6, 5.6))
    steps = [str(s) for s in d["step"].values]
    colours = plt.cm.viridis(np.linspace(0.0, 0.9, len(steps)))
    N = d["N"].values.astype(float)
    for ax, q in zip(axes.flat, FLUXES):
        for k, (st, c) in enumerate(zip(steps, colours)):
            y, e = d[f"{q}_ratio"].values[k], d[f"{q}_ratio_err"].values[k]
            if not np.isfinite(y).any():
                continue
            ax.errorbar(N * (1 + 0.03 * (k - (len(steps) - 1) / 2)), y, yerr=e, fmt="o-", color=c, ms=3, lw=0.8,
                        label=_step_label(st))
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_xscale("log")
        ax.set_title(f"{q}: MD / model", fontsize=9)
        ax.set_xlabel("N")
        lim = axis_limits(d[f"{q}_ratio"].values, d[f"{q}_ratio_err"].values, max_err=FIG5_MAX_ERR, include=(1.0,))
        if lim is not None:
            ax.set_ylim(*lim)
            for k, c in enumerate(colours):
                mark_off_scale(ax, N, d[f"{q}_ratio"].values[k], lim[0], lim[1], color=c)
    axes.flat[0].legend(fontsize=6, frameon=False)
    ax = axes.flat[4]
    n_off = 0
    if "T_xy_dev" in d:
        styles = {"paper": ("o", "-"), "kinetic": ("^", ":"), "corrected": ("s", "--")}
        for m in [str(v) for v in d["model"].values]:
            mk, ls = styles.get(m, ("x", "-."))
            for v, c in (("T_xy", "tab:blue"), ("T_z", "tab:red")):
                ax.errorbar(N, 100 * d[f"{v}_dev"].sel(model=m), yerr=100 * d[f"{v}_dev_err"].sel(model=m),
                            fmt=mk + ls, color=c, ms=3, lw=0.8, mfc="none" if m != "corrected" else None,
                            label=f"{v} {m}")
        ax.axhspan(-5, 5, color="0.9", lw=0)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.legend(fontsize=5.5, frameon=False, ncol=2)
        # the Knudsen points (model off by up to ~150 %) would flatten the rest: arrows at the edge
        ys = 100 * np.concatenate([d[f"{v}_dev"].values.ravel() for v in ("T_xy", "T_z")])
        es = 100 * np.concatenate([d[f"{v}_dev_err"].values.ravel() for v in ("T_xy", "T_z")])
        keep = np.abs(ys) <= FIG6_DEV_CAP
        lim = axis_limits(np.where(keep, ys, np.nan), es, include=(-5.0, 5.0))
        if lim is not None:
            ax.set_ylim(*lim)
            for m in [str(v) for v in d["model"].values]:
                for v, c in (("T_xy", "tab:blue"), ("T_z", "tab:red")):
                    n_off += mark_off_scale(ax, N, 100 * d[f"{v}_dev"].sel(model=m).values, lim[0], lim[1], color=c)
    ax.set_xscale("log")
    ax.set_xlabel("N")
    ax.set_title("model / MD - 1 [%]" + (f" ({n_off} off scale: arrows)" if n_off else ""), fontsize=9)
    ax = axes.flat[5]
    ax.axis("off")
    import textwrap
    lines = [textwrap.fill(f"{_step_label(st)}: {str(a)}", 60, subsequent_indent="    ")
             for st, a in zip(steps, d["step_added"].values)]
    ax.text(0.0, 1.0, "ablation (each step adds one correction)\n" + "\n".join(lines), va="top", fontsize=6,
            transform=ax.transAxes, wrap=True)
    fig.tight_layout()
    return fig
