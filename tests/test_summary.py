"""COMPARISON.md verdicts (granular.summary) on constructed inputs that must give each level."""

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from granular import summary

pytestmark = pytest.mark.unit

EPS = [0.5, 0.7, 0.9]
T11 = {0.5: 0.40, 0.7: 0.55, 0.9: 0.80}


def fig3(shift50, err50=0.001, icpt=0.0, icpt_noise=0.0005):
    rows = []
    for N, shift, err in ((20, 0.0, 0.004), (50, shift50, err50)):
        for e in EPS:
            rows.append(dict(scene="fig3", N=N, e_p=e, f=70.0, theta=T11[e] * (1 + shift), theta_err=err,
                             theory_theta=T11[e], n_collisions=1.0, cpu_time_s=1.0))
    df = pd.DataFrame(rows)
    sig = np.array([0.005, 0.01, 0.015, 0.02, 0.025, 0.03])
    rng = np.random.default_rng(1)
    th = 0.80 + icpt + 0.8 * sig + icpt_noise * rng.standard_normal(sig.size)
    d = xr.Dataset({"theta_eq11_at_md": ("e_p", [T11[e] for e in EPS]),
                    "vary_N_sigma": ("a", sig[:3]), "vary_N_theta": ("a", th[:3]),
                    "vary_N_theta_err": ("a", np.full(3, icpt_noise)),
                    "vary_rp_sigma": ("b", sig[3:]), "vary_rp_theta": ("b", th[3:]),
                    "vary_rp_theta_err": ("b", np.full(3, icpt_noise)), "inset_theta_eq11": 0.80},
                   coords={"e_p": EPS})
    return summary.comparison(df, {"fig3": d})


def claim_line(md, start):
    return next(ln for ln in md.splitlines() if ln.startswith(start))


def test_fig3_agrees_within_errors():
    md = fig3(0.0)
    assert claim_line(md, "- Paper: MD agrees").endswith("**agrees within errors**")
    assert claim_line(md, "- Paper: … independently of N").endswith("**agrees within errors**")
    assert "does not vanish" not in md and claim_line(md, "- Paper (inset)").endswith("**agrees within errors**")


def test_fig3_significant_but_within_the_model_accuracy():
    # N = 50 points 3 % high with 0.1 % errors (like the committed run): no longer plain "agree"
    md = fig3(0.03)
    assert "within the model's accuracy of 5 %, but the deviation is significant" in claim_line(md, "- Paper: MD agrees")
    line = claim_line(md, "- Paper: … independently of N")
    assert "but the deviation is significant" in line and "+3.00%" in line


def test_fig3_disagrees():
    md = fig3(0.08)
    assert claim_line(md, "- Paper: MD agrees").endswith("**disagrees**")
    assert claim_line(md, "- Paper: … independently of N").endswith("**disagrees**")


def test_fig3_inset_intercept_with_its_error():
    md = fig3(0.0, icpt=0.008)
    line = claim_line(md, "- Paper (inset)")
    assert "does not vanish at σ → 0: +0.008" in line and "+1.0" in line          # ~1 % of theta
    assert "but the deviation is significant" in line
    # the same intercept with error bars 20x larger is not significant
    assert claim_line(fig3(0.0, icpt=0.008, icpt_noise=0.01), "- Paper (inset)").endswith("**agrees within errors**")


def test_weighted_line_recovers_intercept_and_error():
    rng = np.random.default_rng(3)
    x = np.linspace(0, 1, 20)
    fits = [summary.weighted_line(x, 0.1 + 2 * x + 0.01 * rng.standard_normal(x.size), np.full(x.size, 0.01))
            for _ in range(400)]
    icpts = np.array([f[0] for f in fits])
    err = float(np.mean([f[1] for f in fits]))
    assert icpts.mean() == pytest.approx(0.1, abs=3 * err / 20)
    assert icpts.std() == pytest.approx(err, rel=0.15)            # the error bar is the scatter


def fig2_md(kurt, n_pp):
    d = xr.Dataset({f"{k}_{c}": v for c in "xyz" for k, v in
                    (("width2", 1.0), ("width2_err", 0.001), ("T_layer", 1.0), ("kurtosis", kurt))})
    d.attrs.update(hist_z_lo=0.0, hist_z_hi=5e-3)
    sc = xr.Dataset({"hist_samples": 1e7, "n_collisions_pp": n_pp, "N": 50, "sim_time_s": 1000.0,
                     "dt_sample": 2e-3})
    return summary.comparison(pd.DataFrame(), {"fig2": d}, scenes={"fig2": sc})


def test_fig2_kurtosis_uses_its_standard_error():
    # layer share 1e7 / (50 x 5e5) = 0.4; 2 x 5e5 renewals -> n_eff 4e5, sigma_kappa = 0.0077
    assert summary.layer_independent_samples(xr.Dataset({"hist_samples": 1e7, "n_collisions_pp": 5e5, "N": 50,
                                                         "sim_time_s": 1000.0, "dt_sample": 2e-3})) == pytest.approx(4e5)
    line = lambda md: claim_line(md, "- Paper: the velocity components")     # noqa: E731
    assert line(fig2_md(3.01, 5e5)).endswith("**agrees within errors**")
    assert "but the deviation is significant" in line(fig2_md(2.86, 5e5))    # 18 sigma, 4.7 %
    assert line(fig2_md(2.5, 5e5)).endswith("**disagrees**")                 # passed the old |k-3| <= 0.5
    assert line(fig2_md(2.86, 50)).endswith("**agrees within errors**")      # few renewals: large error
    assert "n/a" in line(summary.comparison(pd.DataFrame(), {"fig2": fig2_md.__globals__["xr"].Dataset(
        {f"{k}_{c}": 1.0 for c in "xyz" for k in ("width2", "T_layer", "kurtosis")})}))


def test_fig4_each_level():
    def md(scale, err):
        df = pd.DataFrame([dict(scene="fig4", N=N, T_xy=0.1 * scale, T_xy_err=err, theory_T_xy=0.1,
                                T_z=0.5 * scale, T_z_err=5 * err, theory_T_z=0.5, rel_dev_T_xy=scale - 1,
                                rel_dev_T_z=scale - 1, n_collisions=1.0, cpu_time_s=1.0) for N in (10, 20, 50)])
        d = xr.Dataset({"N_peak_theory": 20.0, "N_peak_md": 20.0})
        return claim_line(summary.comparison(df, {"fig4": d}), "- Paper: MD compares")
    assert md(1.001, 1e-3).endswith("**agrees within errors**")
    assert "but the deviation is significant" in md(1.03, 1e-5)
    assert md(1.2, 1e-5).endswith("**disagrees**") and "3 disagrees" not in md(1.2, 1e-5)
    assert "6 disagrees" in md(1.2, 1e-5)


def test_fig4_corrected_model_is_judged_from_n35_on():
    """The corrected model's claim at N >= 35 ignores the Knudsen points below, and still fails
    when a point at N >= 35 is off by more than the tolerance."""
    def md(scale_big):
        rows = []
        for N, scale in ((10, 1.3), (50, scale_big), (100, 1.0)):
            rows.append(dict(scene="fig4", N=N, T_xy=0.1, T_xy_err=1e-4, theory_T_xy=0.08, T_z=0.5, T_z_err=5e-4,
                             theory_T_z=0.4, rel_dev_T_xy=0.25, rel_dev_T_z=0.25, corr_T_xy=0.1 / scale,
                             corr_T_z=0.5 / scale, n_collisions=1.0, cpu_time_s=1.0))
        d = xr.Dataset({"N_peak_theory": 20.0, "N_peak_md": 50.0})
        return claim_line(summary.comparison(pd.DataFrame(rows), {"fig4": d}),
                          "- Not in the paper: the corrected model")
    good, bad = md(1.0), md(1.08)
    assert "at N ≥ 35 (the comparison's chosen cut): 4 agrees within errors: **agrees within errors**" in good
    assert "at every N:" in good and "2 disagrees" in good            # N = 10, T_xy and T_z
    assert "at N ≥ 35 (the comparison's chosen cut): 2 agrees within errors, 2 disagrees: **disagrees**" in bad


def test_validity_markdown_marks_knudsen_points_and_judges_the_rest():
    d = xr.Dataset(coords={"point": [0, 1, 2], "model": ["paper", "corrected"]})
    d["scene"] = ("point", ["validity_a"] * 3)
    d["N"] = ("point", [10.0, 100.0, 200.0])
    d["pp_per_plate"] = ("point", [0.5, 3.0, 4.0])
    for v in ("T_xy", "T_z"):
        d[f"{v}_dev"] = (("model", "point"), [[-0.4, -0.2, -0.15], [0.3, 0.01, -0.07]])
        d[f"{v}_dev_err"] = (("model", "point"), np.full((2, 3), 0.005))
    md = summary.validity_markdown(d)
    assert "| validity_a | 10 | 0.50 (K) |" in md and "| validity_a | 100 | 3.00 |" in md
    assert "- corrected: outside the Knudsen regime, largest |deviation| 7.0%; 2 of 4 values within 5 %." in md
    assert "- paper: outside the Knudsen regime, largest |deviation| 20.0%; 0 of 4 values within 5 %." in md
