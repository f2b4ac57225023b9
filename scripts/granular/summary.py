"""Every MD point against the model (results/summary.csv) and the paper's claims against our numbers
(paper_figures/COMPARISON.md). Used by the ``summary`` rule; no snakemake import.
"""
from __future__ import annotations

import math

import numpy as np

from . import checks
from .params import GRID_AXES, UNITS

PHYS = GRID_AXES
COLUMNS_UNITS = {   # the parameters' units from granular.params ("": none, e.g. drive)
    "scene": "", "run_file": "", **{k: UNITS.get(k, "") for k in PHYS},
    "theta": "1", "theta_err": "1", "T_xy": "m2 s-2", "T_xy_err": "m2 s-2",
    "T_z": "m2 s-2", "T_z_err": "m2 s-2", "theory_theta": "1", "theory_T_xy": "m2 s-2", "theory_T_z": "m2 s-2",
    "dev_theta_sigma": "1", "dev_T_xy_sigma": "1", "dev_T_z_sigma": "1", "rel_dev_theta": "1",
    "rel_dev_T_xy": "1", "rel_dev_T_z": "1",
    "corr_theta": "1", "corr_T_xy": "m2 s-2", "corr_T_z": "m2 s-2", "dev_corr_theta_sigma": "1",
    "dev_corr_T_xy_sigma": "1", "dev_corr_T_z_sigma": "1", "rel_dev_corr_theta": "1", "rel_dev_corr_T_xy": "1",
    "rel_dev_corr_T_z": "1",
    "n_collisions": "1", "n_collisions_pp": "1", "n_collisions_plate": "1", "cpu_time_s": "s", "sim_time_s": "s",
    "stop_reason": "",
}
QUANTITIES = ("theta", "T_xy", "T_z")


def scene_points(name, ds):
    """Rows (dicts) of one scene dataset: one per grid cell with a run."""
    dims = list(ds["theta"].dims)
    st = ds.stack(point=dims) if dims else ds.expand_dims(point=[0])
    rows = []
    for k in range(st.sizes["point"]):
        p = st.isel(point=k)
        if "has_run" in p and not bool(p["has_run"]):
            continue
        row = {"scene": name, "run_file": str(p["run_file"].values) if "run_file" in p else ""}
        for n in PHYS:
            if n in p.variables:
                v = p[n].values
                row[n] = v.item() if hasattr(v, "item") else v
            elif f"base_{n}" in ds.attrs:
                row[n] = ds.attrs[f"base_{n}"]
            elif n in ds.attrs:
                row[n] = ds.attrs[n]
        row["N"] = int(row["N"])
        row["drive"] = str(row.get("drive", ds.attrs.get("drive", "")))
        for out, src in (("theta", "theta"), ("T_xy", "T_xy_mean"), ("T_z", "T_z_mean")):
            row[out] = float(p[src])
            row[out + "_err"] = float(p[src + "_err"])
        for c in ("n_collisions", "n_collisions_pp", "n_collisions_plate", "cpu_time_s", "sim_time_s"):
            row[c] = float(p[c]) if c in p else math.nan
        row["stop_reason"] = str(p["stop_reason"].values) if "stop_reason" in p else ""
        rows.append(row)
    return rows


def table(scenes: dict, theory_point):
    """DataFrame of every MD point with the model's prediction and the deviation in error units.

    ``theory_point(**physics) -> {"theory_T_xy", "theory_T_z", "theory_theta"}`` solves eqs. (4),
    (5), (8)-(13) as printed; keys ``corr_*`` (optional) are the corrected model's.
    """
    import pandas as pd
    rows = []
    for name, ds in scenes.items():
        for row in scene_points(name, ds):
            th = theory_point(**{k: row[k] for k in PHYS})
            # the printed model (theory_*, dev_*) and, where given, the corrected one (corr_*, dev_corr_*)
            for pred, dev in (("theory_{}", "{}"), ("corr_{}", "corr_{}")):
                for q in QUANTITIES:
                    key = pred.format(q)
                    if key not in th:
                        continue
                    row[key] = float(th[key])
                    d = row[q] - row[key]
                    row[f"dev_{dev.format(q)}_sigma"] = d / row[q + "_err"] if row[q + "_err"] > 0 else math.nan
                    row[f"rel_dev_{dev.format(q)}"] = d / row[key] if row[key] else math.nan
            rows.append(row)
    df = pd.DataFrame(rows)
    return df[[c for c in COLUMNS_UNITS if c in df.columns]]


def write_csv(df, path, provenance: dict):
    """CSV with a commented header: units of every column and the provenance."""
    from .io import atomic_write

    def write(tmp):
        with open(tmp, "w") as fh:
            fh.write("# summary of every MD point vs the model; read with pandas.read_csv(path, comment='#')\n")
            fh.write("# units: " + "; ".join(f"{c}={COLUMNS_UNITS[c] or '-'}" for c in df.columns) + "\n")
            fh.write("# provenance: " + "; ".join(f"{k}={v}" for k, v in provenance.items()) + "\n")
            df.to_csv(fh, index=False, float_format="%.10g")
    return atomic_write(path, write)


# --------------------------------------------------------------------------- COMPARISON.md
def _verdict(ok: bool | None) -> str:
    """Yes/no claims (orderings, signs) that have no size to compare."""
    return "n/a" if ok is None else ("**agree**" if ok else "**disagree**")


def _level_text(level, rel_tol) -> str:
    """A three-level verdict (granular.checks.verdict) as report text."""
    if level is None:
        return "n/a"
    if level == checks.WITHIN_ACCURACY:
        return f"**agrees within the model's accuracy of {100 * rel_tol:g} %, but the deviation is significant**"
    return f"**{level}**"


def _short(level) -> str:
    return {checks.AGREE: "yes", checks.WITHIN_ACCURACY: "within tol., significant", checks.DISAGREE: "no"}[level]


def _claim(levels, rel_tol) -> str:
    """Verdict of a claim over several values: the worst point's level, and how many of each."""
    levels = list(levels)
    worst = checks.combine_verdicts(levels)
    counts = ", ".join(f"{sum(v == k for v in levels)} {k}" for k in checks.LEVELS if any(v == k for v in levels))
    return f"{counts}: {_level_text(worst, rel_tol)}"


def kurtosis_se(n_eff):
    """Standard error of the sample kurtosis of n_eff independent Gaussian values, sqrt(24/n_eff)."""
    return math.sqrt(24.0 / n_eff) if n_eff and n_eff > 0 else math.nan


def layer_independent_samples(scene):
    """Independent velocities in the histogram layer, estimated as the pair collisions' velocity
    renewals there: 2 N_pp times the layer's share of particle-samples (elastic wall reflections
    and plate hits do not renew v_x^2, v_y^2, so they are left out: the estimate errs towards a
    larger error). The samples (every profile tick) are correlated between collisions, so
    hist_samples itself would make the kurtosis error far too small. nan without the counts."""
    if scene is None:
        return math.nan
    sc = scene.squeeze(drop=True)

    def get(k):
        if k in sc.variables:
            return float(sc[k])
        return float(sc.attrs[k]) if k in sc.attrs else math.nan
    dt = next((x for x in (get("dt_profile_used"), get("dt_sample_used"), get("dt_sample")) if math.isfinite(x)), math.nan)
    share = get("hist_samples") / (get("N") * get("sim_time_s") / dt)
    n = min(get("hist_samples"), 2.0 * get("n_collisions_pp") * share)
    return float(n) if math.isfinite(n) else math.nan


def weighted_line(x, y, err):
    """Straight line y = icpt + slope x by weighted least squares (weights 1/err^2).

    Returns (icpt, icpt_err, slope, slope_err, chi2_dof). The errors are scaled by sqrt(chi2/dof)
    when that exceeds 1 (scatter beyond the error bars), never shrunk below the error bars'."""
    x, y, err = (np.asarray(v, dtype=float) for v in (x, y, err))
    w = 1.0 / err ** 2
    A = np.stack([np.ones_like(x), x], axis=1)
    cov = np.linalg.inv(A.T @ (A * w[:, None]))
    b = cov @ (A.T @ (w * y))
    dof = max(x.size - 2, 1)
    chi2 = float(np.sum(w * (y - A @ b) ** 2)) / dof
    cov = cov * max(chi2, 1.0)
    return float(b[0]), float(math.sqrt(cov[0, 0])), float(b[1]), float(math.sqrt(cov[1, 1])), chi2


N_DILUTE_FIG4 = 35   # Fig. 4: the corrected model is judged from here on (a chosen cut, reported with pp/plate)


def _inset_corrected(df, d, theta_eq11):
    """(sigma, theta_corrected - theta_eq11) at the Fig. 3 inset's MD points, or None."""
    sub = df[df["scene"] == "fig3_inset"] if len(df) and "corr_theta" in df else None
    if sub is None or not len(sub) or "vary_N_N" not in d.coords:
        return None
    sig, dev = [], []
    base_rp = float(sub["r_p"].mode().iloc[0])
    base_N = int(sub["N"].mode().iloc[0])
    for name, dim in (("vary_N", "N"), ("vary_rp", "r_p")):
        for x, sg in zip(d[f"{name}_{dim}"].values, d[f"{name}_sigma"].values):
            if dim == "N":
                m = sub[(sub["N"] == int(x)) & np.isclose(sub["r_p"], base_rp)]
            else:
                m = sub[np.isclose(sub["r_p"], float(x)) & (sub["N"] == base_N)]
            if len(m) and math.isfinite(sg):
                sig.append(float(sg))
                dev.append(float(m["corr_theta"].iloc[0]) - theta_eq11)
    return (np.array(sig), np.array(dev)) if len(sig) >= 3 else None


def comparison(df, figs: dict, n_sigma=3.0, rel_tol=0.05, scenes=None) -> str:
    """Markdown: figure by figure, the paper's claim, our numbers and a verdict (granular.checks.verdict)."""
    scenes = scenes or {}
    L = ["# Paper vs this reproduction", "",
         f"Generated by the `summary` rule. Each MD value is compared with the model twice: its significance "
         f"(MD − model)/σ and its size (MD − model)/model. Verdicts: **agrees within errors** (within {n_sigma:g}σ); "
         f"**agrees within the model's accuracy of {100 * rel_tol:g} %, but the deviation is significant** "
         f"(more than {n_sigma:g}σ, at most {100 * rel_tol:g} %); **disagrees** (otherwise). A claim over several "
         "values gets its worst value's verdict. Yes/no claims (orderings) are marked agree/disagree. "
         "Every number comes from `results/summary.csv` or the figure sidecars `results/figures/*.nc`.", ""]
    if "fig1" in figs:
        d = figs["fig1"]
        L += ["## Fig. 1 — temperature profiles", ""]
        rows = []
        var = {}
        for p in d["panel"].values:
            e = d.sel(panel=p)
            ok = e["valid"].values.astype(bool)
            tx, ty, tz = (e[v].values[ok] for v in ("T_x", "T_y", "T_z"))
            sx, sy = e["T_x_err"].values[ok], e["T_y_err"].values[ok]
            dxy = np.nanmedian(np.abs(tx - ty) / np.hypot(sx, sy))
            rel_xy = np.nanmean(np.abs(tx - ty)) / np.nanmean(0.5 * (tx + ty))
            th, th_e = float(e["theta_md"]), float(e["theta_md_err"])
            w = e["n"].values[ok]
            tz_mean = np.nansum(w * tz) / np.nansum(w)
            var[p] = float(np.sqrt(np.nansum(w * (tz - tz_mean) ** 2) / np.nansum(w)) / tz_mean)
            rows.append((p, dxy, rel_xy, th, th_e, var[p], float(e["z_max_valid"])))
        L += ["| panel | median abs(T_x−T_y)/σ | mean abs(T_x−T_y)/T_xy | θ = T_xy/T_z (bulk) | density-weighted rms variation of T_z(z) | valid z up to [m] |",
              "|---|---|---|---|---|---|"]
        L += [f"| {p} | {a:.2f} | {b:.3%} | {c:.4f} ± {e_:.4f} | {v:.3%} | {z:.3g} |" for p, a, b, c, e_, v, z in rows]
        # significance: the median |T_x - T_y|/sigma (0.67 for pure noise); size: the mean relative difference
        xy = [checks.AGREE if r[1] <= n_sigma else (checks.WITHIN_ACCURACY if r[2] <= rel_tol else checks.DISAGREE)
              for r in rows]
        tz_ok = all(r[3] + n_sigma * r[4] < 1 for r in rows)
        L += ["", f"- Paper: T_x(z) and T_y(z) practically coincide. Ours: see columns 2–3: {_claim(xy, rel_tol)}",
              f"- Paper: T_z is significantly larger than T_x, T_y. Ours: θ < 1 by more than {n_sigma:g}σ in every panel: "
              f"{_verdict(tz_ok)}"]
        if set(var) >= {"a", "b"}:
            L += [f"- Paper: the z-dependence is more pronounced with dissipative walls (b) than with reflecting ones (a). "
                  f"Ours: rms variation {var['a']:.2%} (a) vs {var['b']:.2%} (b): {_verdict(var['b'] > var['a'])}"]
            big = all(1 - r[3] > r[5] for r in rows)
            L += [f"- Paper: the vertical/horizontal difference matters more than the z-dependence. Ours: 1 − θ vs rms variation "
                  f"per panel: {', '.join(f'{1 - r[3]:.3f} vs {r[5]:.3f}' for r in rows)}: {_verdict(big)}"]
        L += [""]
    if "fig2" in figs:
        d = figs["fig2"]
        n_eff = layer_independent_samples(scenes.get("fig2"))
        k_se = kurtosis_se(n_eff)
        L += ["## Fig. 2 — velocity distributions in the layer", "",
              f"Layer {1e3 * d.attrs.get('hist_z_lo', 0):g}–{1e3 * d.attrs.get('hist_z_hi', 0):g} mm. Kurtosis error "
              f"sqrt(24/n_eff) with n_eff ≈ {n_eff:.3g} independent velocities in the layer (its velocity renewals "
              "by collisions; consecutive samples of one particle are correlated).", "",
              "| component | fitted width² [m²/s²] | layer T_i [m²/s²] | width²/T_i | kurtosis (Gaussian: 3) | (κ − 3)/σ_κ |",
              "|---|---|---|---|---|---|"]
        w_lv, k_lv, kurts = [], [], []
        for c in "xyz":
            w2 = float(d[f"width2_{c}"])
            w2e = float(d[f"width2_{c}_err"]) if f"width2_{c}_err" in d else math.nan
            T = float(d[f"T_layer_{c}"]) if f"T_layer_{c}" in d else math.nan
            k = float(d[f"kurtosis_{c}"])
            kurts.append(k)
            if math.isfinite(T):
                w_lv.append(checks.verdict(w2, w2e, T, rel_tol, n_sigma)["level"])
            kv = checks.verdict(k, k_se, 3.0, rel_tol, n_sigma) if math.isfinite(k_se) else None
            k_lv += [kv["level"]] if kv else []
            L += [f"| v_{c} | {w2:.4g} ± {w2e:.2g} | {T:.4g} | {w2 / T:.3f} | {k:.3f} ± {k_se:.2g} | "
                  f"{kv['sigma'] if kv else math.nan:+.1f} |"]
        L += ["", f"- Paper: the velocity components are Gaussian to a very good approximation. Ours: kurtoses "
              f"{', '.join(f'{k:.2f}' for k in kurts)} against 3 (size: κ/3 − 1): "
              + (_claim(k_lv, rel_tol) if k_lv else "n/a (no sample count in the scene)"),
              "- Fitted widths vs the layer's temperatures (fit error only; T_i's error is smaller): "
              + (_claim(w_lv, rel_tol) if w_lv else "n/a"), ""]
    sub = df[df["scene"] == "fig3"] if len(df) else df
    if "fig3" in figs and len(sub):
        d = figs["fig3"]
        L += ["## Fig. 3 — θ vs e_p (reflecting walls)", "",
              "| N | e_p | f [Hz] | θ MD | θ eq. (11) | (MD − eq. 11)/σ | rel. dev. | verdict |", "|---|---|---|---|---|---|---|---|"]
        th11 = dict(zip(d["e_p"].values.tolist(), d["theta_eq11_at_md"].values.tolist()))
        levels, dev_by = [], {}
        for _, r in sub.sort_values(["N", "e_p"]).iterrows():
            t11 = th11.get(r["e_p"], r["theory_theta"])
            v = checks.verdict(r["theta"], r["theta_err"], t11, rel_tol, n_sigma)
            levels.append(v["level"])
            dev_by[(int(r["N"]), r["e_p"])] = (r["theta"] - t11, r["theta_err"], t11)
            L += [f"| {r['N']} | {r['e_p']:g} | {r['f']:g} | {r['theta']:.4f} ± {r['theta_err']:.4f} | {t11:.4f} | "
                  f"{v['sigma']:.1f} | {v['rel']:+.2%} | {_short(v['level'])} |"]
        L += ["", f"- Paper: MD agrees excellently with eq. (11). Ours: {_claim(levels, rel_tol)}"]
        if "corr_theta" in sub:
            cl = [checks.verdict(r["theta"], r["theta_err"], r["corr_theta"], rel_tol, n_sigma)["level"]
                  for _, r in sub.iterrows()]
            L += [f"- Not in the paper: the corrected model (derived corrections, `scripts/granular/MODEL.md`) "
                  f"against the same points, θ MD − θ corrected: {sub['rel_dev_corr_theta'].min():+.2%} … "
                  f"{sub['rel_dev_corr_theta'].max():+.2%} ({sub['dev_corr_theta_sigma'].abs().max():.1f}σ at most): "
                  f"{_claim(cl, rel_tol)}"]
        Ns = sorted({k[0] for k in dev_by})
        if len(Ns) >= 2:
            n1, n2 = Ns[0], Ns[-1]
            eps = sorted({k[1] for k in dev_by if (n1, k[1]) in dev_by and (n2, k[1]) in dev_by})
            nd = [checks.difference_verdict(dev_by[(n1, e)][0], dev_by[(n1, e)][1], dev_by[(n2, e)][0],
                                            dev_by[(n2, e)][1], dev_by[(n1, e)][2], rel_tol, n_sigma) for e in eps]
            if nd:
                L += [f"- Paper: … independently of N. Ours: (MD − eq. 11) at N = {n2} minus at N = {n1}, per e_p: "
                      + ", ".join(f"{e:g}: {v['rel']:+.2%} ({v['sigma']:+.1f}σ)" for e, v in zip(eps, nd))
                      + f": {_claim([v['level'] for v in nd], rel_tol)}"]
        if "vary_N_sigma" in d:
            sig = np.concatenate([d["vary_N_sigma"].values, d["vary_rp_sigma"].values])
            t_in = float(d["inset_theta_eq11"])
            dev = np.concatenate([d["vary_N_theta"].values, d["vary_rp_theta"].values]) - t_in
            err = np.concatenate([d["vary_N_theta_err"].values, d["vary_rp_theta_err"].values])
            ok = np.isfinite(sig) & np.isfinite(dev) & np.isfinite(err) & (err > 0)
            if ok.sum() >= 3:
                icpt, icpt_e, slope, slope_e, chi2 = weighted_line(sig[ok], dev[ok], err[ok])
                v = checks.verdict(icpt, icpt_e, 0.0, math.inf, n_sigma)
                size = icpt / t_in
                level = v["level"] if v["level"] == checks.AGREE else (checks.WITHIN_ACCURACY if abs(size) <= rel_tol
                                                                       else checks.DISAGREE)
                finding = ("" if level == checks.AGREE else
                           f" The deviation does not vanish at σ → 0: {icpt:+.4f} ± {icpt_e:.4f} "
                           f"({v['sigma']:+.1f}σ, {size:+.2%} of θ_eq11).")
                L += [f"- Paper (inset): the remaining deviations are finite-size (density) effects, i.e. vanish as σ → 0. "
                      f"Ours (weighted fit, χ²/dof = {chi2:.2f}): θ_MD − θ_eq11 = ({icpt:+.4f} ± {icpt_e:.4f}) + "
                      f"({slope:+.3f} ± {slope_e:.3f}) σ over σ ∈ [{sig[ok].min():.3g}, {sig[ok].max():.3g}].{finding} "
                      f"{_level_text(level, rel_tol)}"]
                corr = _inset_corrected(df, d, t_in)
                if corr is not None:
                    c_sig, c_dev = corr
                    c_icpt, _, c_slope, _, _ = weighted_line(c_sig, c_dev, np.ones_like(c_dev))
                    L += [f"- Not in the paper: the corrected model at the same inset points gives θ_corr − θ_eq11 = "
                          f"{c_icpt:+.4f} + {c_slope:+.3f} σ (a line through its values; MD: {icpt:+.4f} + {slope:+.3f} σ). "
                          f"Its slope is {c_slope / slope:.2f} of the measured one"
                          + (f", {abs(c_slope - slope) / slope_e:.1f}σ of the fit's slope error away." if slope_e > 0 else ".")]
        L += [""]
    sub = df[df["scene"] == "fig4"] if len(df) else df
    if "fig4" in figs and len(sub):
        d = figs["fig4"]
        L += ["## Fig. 4 — T_xy and T_z vs N (dissipative walls)", "",
              "| N | T_xy MD | T_xy model | rel. dev. | (MD − model)/σ | T_z MD | T_z model | rel. dev. | (MD − model)/σ |",
              "|---|---|---|---|---|---|---|---|---|"]
        levels = []
        for _, r in sub.sort_values("N").iterrows():
            vx = checks.verdict(r["T_xy"], r["T_xy_err"], r["theory_T_xy"], rel_tol, n_sigma)
            vz = checks.verdict(r["T_z"], r["T_z_err"], r["theory_T_z"], rel_tol, n_sigma)
            levels += [vx["level"], vz["level"]]
            L += [f"| {r['N']} | {r['T_xy']:.4g} ± {r['T_xy_err']:.2g} | {r['theory_T_xy']:.4g} | {vx['rel']:+.1%} | "
                  f"{vx['sigma']:+.1f} | {r['T_z']:.4g} ± {r['T_z_err']:.2g} | {r['theory_T_z']:.4g} | {vz['rel']:+.1%} | "
                  f"{vz['sigma']:+.1f} |"]
        Np, Nmd = float(d["N_peak_theory"]), float(d["N_peak_md"])
        Ns = sorted(sub["N"])
        interior = Ns[0] < Nmd < Ns[-1]
        L += ["", f"- Paper: MD compares very well with the model. Ours, T_xy and T_z at every N: {_claim(levels, rel_tol)}",
              f"- Paper: T_xy first increases with N, then decreases. Model peak at N ≈ {Np:g}; MD maximum at N = {Nmd:g} "
              f"(interior of the MD range {Ns[0]}–{Ns[-1]}: {'yes' if interior else 'no'}): {_verdict(interior)}"]
        if "corr_T_xy" in sub:
            L += ["", "Corrected model (derived corrections only, each switchable: `scripts/granular/MODEL.md`; "
                  "Fig. 6 shows which correction closes which part of each flux):", "",
                  "| N | T_xy MD | T_xy corrected | rel. dev. | (MD − model)/σ | T_z MD | T_z corrected | rel. dev. | "
                  "(MD − model)/σ |", "|---|---|---|---|---|---|---|---|---|"]
            big_lv, all_lv = [], []
            for _, r in sub.sort_values("N").iterrows():
                vx = checks.verdict(r["T_xy"], r["T_xy_err"], r["corr_T_xy"], rel_tol, n_sigma)
                vz = checks.verdict(r["T_z"], r["T_z_err"], r["corr_T_z"], rel_tol, n_sigma)
                all_lv += [vx["level"], vz["level"]]
                if r["N"] >= N_DILUTE_FIG4:
                    big_lv += [vx["level"], vz["level"]]
                L += [f"| {r['N']} | {r['T_xy']:.4g} ± {r['T_xy_err']:.2g} | {r['corr_T_xy']:.4g} | {vx['rel']:+.1%} | "
                      f"{vx['sigma']:+.1f} | {r['T_z']:.4g} ± {r['T_z_err']:.2g} | {r['corr_T_z']:.4g} | "
                      f"{vz['rel']:+.1%} | {vz['sigma']:+.1f} |"]
            pp = ""
            if {"n_collisions_pp", "n_collisions_plate"} <= set(sub.columns):
                s_ = sub.sort_values("N")
                ratio = 2.0 * s_["n_collisions_pp"].values / s_["n_collisions_plate"].values
                pp = (" A particle's pair collisions per plate collision (2 n_pp / n_plate, measured): "
                      + ", ".join(f"{n}: {x:.2f}" for n, x in zip(s_["N"].values, ratio)) + ".")
            L += ["", f"- Not in the paper: the corrected model against the MD at N ≥ {N_DILUTE_FIG4} (the "
                  f"comparison's chosen cut): {_claim(big_lv, rel_tol)}; at every N: {_claim(all_lv, rel_tol)}. "
                  "Towards small N the gas becomes a Knudsen gas (particles go from plate to plate with ever "
                  "fewer pair collisions between): the dilute-gas picture of homogeneous, Maxwellian "
                  f"temperatures fails there, and no correction is fitted to it.{pp}"]
        if "T_z_kinetic_theory_at_md" in d:
            big = sub["N"].values >= 20
            devs = {v: (sub[v].values / d[f"{v}_kinetic_theory_at_md"].sel(N=sub["N"].values).values - 1)
                    for v in ("T_xy", "T_z")}
            L += [f"- Not in the paper: with eq. (13) times sqrt(2) (the Maxwellian flux n(0) sqrt(T_z/2π) at the "
                  f"plate, as eq. (12) uses at the walls; dotted lines) the deviations at N ≥ 20 are "
                  f"T_xy {devs['T_xy'][big].min():+.1%} … {devs['T_xy'][big].max():+.1%}, "
                  f"T_z {devs['T_z'][big].min():+.1%} … {devs['T_z'][big].max():+.1%}, against "
                  f"T_xy {sub['rel_dev_T_xy'].values[big].min():+.1%} … {sub['rel_dev_T_xy'].values[big].max():+.1%}, "
                  f"T_z {sub['rel_dev_T_z'].values[big].min():+.1%} … {sub['rel_dev_T_z'].values[big].max():+.1%} "
                  f"with eq. (13) as printed."]
        L += [""]
    if "fig5" in figs:
        d = figs["fig5"]
        L += ["## Fig. 5 — energy fluxes vs the model at the measured temperatures (not in the paper)", "",
              "| scene | flux | mean ratio | min | max |", "|---|---|---|---|---|"]
        names = sorted({str(v).rsplit("_point", 1)[0] for v in d.coords if str(v).endswith("_point")})
        for n in names:
            for q in ("Q_in", "Q_pp", "Q_w", "Q_z"):
                y = d[f"{n}_{q}_ratio"].values
                y = y[np.isfinite(y)]
                if len(y):
                    L += [f"| {n} | {q} | {y.mean():.3f} | {y.min():.3f} | {y.max():.3f} |"]
        L += ["", "The paper makes no claim here; ratios far from 1 point at the flux formula that limits the model.", ""]
    if "fig6" in figs:
        d = figs["fig6"]
        L += ["## Fig. 6 — which correction closes which flux (not in the paper)", "",
              "Fig. 4 scene, MD flux / model flux at the MD's own temperatures, the printed model and then each "
              "derived correction added in turn (mean over the MD points, min … max):", "",
              "| step | added | Q_in | Q_pp | Q_w | Q_z |", "|---|---|---|---|---|---|"]
        for k, st in enumerate(d["step"].values):
            cells = []
            for q in ("Q_in", "Q_pp", "Q_w", "Q_z"):
                y = d[f"{q}_ratio"].values[k]
                y = y[np.isfinite(y)]
                cells.append(f"{y.mean():.3f} ({y.min():.3f} … {y.max():.3f})" if len(y) else "n/a")
            L += [f"| `{st}` | {d['step_added'].values[k]} | " + " | ".join(cells) + " |"]
        L += ["", "A ratio of 1 means the model's flux formula, at the measured temperatures, equals the MD's "
              "measured flux; what stays away from 1 after the last step is not explained by the derived "
              "corrections."]
        dilute = d["N"].values >= N_DILUTE_FIG4
        if dilute.any():
            last = {q: d[f"{q}_ratio"].values[-1][dilute] for q in ("Q_in", "Q_pp", "Q_w", "Q_z")}
            span = ", ".join(f"{q} {np.nanmin(v):.3f} … {np.nanmax(v):.3f}" for q, v in last.items())
            L += ["", f"Why (N ≥ {N_DILUTE_FIG4}, after the last step: {span}): the plate input, the pair "
                  "dissipation and the wall loss are accounted for by the corrections; Q_z, the energy the "
                  "pair collisions move from the vertical to the horizontal directions, stays above the MD. The "
                  "model takes the temperatures as uniform, but the pair collisions happen near the plate, "
                  "where θ is higher than the box average, so eq. (8) at the box's θ transfers too much; "
                  "that keeps the corrected T_z a few per cent low (Fig. 4). Below that N the gas is a "
                  "Knudsen gas and every flux departs (scripts/granular/MODEL.md, 'Not corrected')."]
        L += [""]
    L += ["## Cost", "", f"{len(df)} MD points, {df['n_collisions'].sum():.3g} collisions, "
          f"{df['cpu_time_s'].sum():.0f} CPU s of event loop (shared runs counted once per scene)." if len(df) else "", ""]
    return "\n".join(L)


def theory_point(N, r_p, L, e_p, e_w, drive, f, a, g):
    """The printed model (via granular.theory.theory_grid on singleton lists, its documented API)
    and the corrected model (granular.theory.solve, model='corrected') at one point."""
    from .theory import solve, theory_grid
    ds = theory_grid(N=[int(N)], r_p=[float(r_p)], L=[float(L)], e_p=[float(e_p)], e_w=[float(e_w)],
                     drive=[str(drive)], f=[float(f)], a=[float(a)], g=[float(g)])
    out = {f"theory_{k}": float(ds[k].values.reshape(-1)[0]) for k in QUANTITIES}
    c = solve(int(N), float(r_p), float(L), float(e_p), float(e_w), str(drive), float(a), float(f), g=float(g),
              model="corrected")
    ok = bool(c.converged)                 # an unconverged solve is no prediction
    out.update({f"corr_{k}": float(getattr(c, k)) if ok else math.nan for k in QUANTITIES})
    return out


def validity_markdown(d, rel_tol=0.05, knudsen=2.0) -> str:
    """paper_figures/VALIDITY.md: every held-out point's model / MD - 1 for each model (the validity
    map's data, granular.figures.validity_data), Knudsen points (pair collisions per plate
    collision below ``knudsen``) marked, and per model the worst deviation outside them."""
    models = [str(m) for m in d["model"].values]
    L = ["# Where the model holds: held-out points (not in the paper)", "",
         "Generated by the `validity` rule (`snakemake -j2 validity`, not part of `all`) from "
         "`results/figures/validity.nc`. Entries are model / MD − 1 for T_xy and T_z; a point is in the "
         f"Knudsen regime (K) when a particle has fewer than {knudsen:g} pair collisions per plate collision "
         "(2 n_pp / n_plate): there the dilute-gas picture breaks down, and no correction is fitted to it.", "",
         "| scene | N | pp/plate | " + " | ".join(f"{m} T_xy | {m} T_z" for m in models) + " |",
         "|---|---|---|" + "---|---|" * len(models)]
    kn = d["pp_per_plate"].values < knudsen
    for i in range(d.sizes["point"]):
        cells = []
        for m in models:
            for v in ("T_xy", "T_z"):
                x, e = float(d[f"{v}_dev"].sel(model=m).values[i]), float(d[f"{v}_dev_err"].sel(model=m).values[i])
                cells.append(f"{x:+.1%} ± {e:.1%}")
        N = d["N"].values[i] if "N" in d else math.nan
        L.append(f"| {d['scene'].values[i]} | {N:g} | {d['pp_per_plate'].values[i]:.2f}{' (K)' if kn[i] else ''} | "
                 + " | ".join(cells) + " |")
    L += [""]
    for m in models:
        dev = np.abs(np.concatenate([d["T_xy_dev"].sel(model=m).values[~kn], d["T_z_dev"].sel(model=m).values[~kn]]))
        if dev.size:
            within = int((dev <= rel_tol).sum())
            L.append(f"- {m}: outside the Knudsen regime, largest |deviation| {np.nanmax(dev):.1%}; "
                     f"{within} of {dev.size} values within {100 * rel_tol:g} %.")
    return "\n".join(L) + "\n"
