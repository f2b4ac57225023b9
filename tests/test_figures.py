"""Figure data and drawing (granular.figures) on small constructed datasets: axis limits that follow
the data (Figs. 4, 5), the corrected-model line set of Fig. 4, the ablation figure fig6 and the
validity map. No MD and no theory solve: scenes, theory files and the fluxes function are fakes."""
import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import xarray as xr  # noqa: E402

from granular import figures  # noqa: E402

pytestmark = pytest.mark.unit

FLUXES = ("Q_in", "Q_pp", "Q_w", "Q_z")
PHYS = dict(r_p=1.18e-3, L=4.8e-2, e_p=0.95, e_w=0.95, f=30.0, a=1e-3, g=9.81)


def fake_scene(N, T_xy, T_z, rel_err=0.01, fluxes=None, has_run=None, extra_dim=None, **phys):
    """A scene dataset as granular.scenes.combine writes it, along N (optionally a second dim)."""
    N = np.asarray(N, dtype=float)
    p = {**PHYS, **phys}
    ds = xr.Dataset(coords={"N": N})
    shape = (len(N),)
    ds["T_xy_mean"] = ("N", np.asarray(T_xy, float))
    ds["T_z_mean"] = ("N", np.asarray(T_z, float))
    ds["T_xy_mean_err"] = rel_err * ds["T_xy_mean"]
    ds["T_z_mean_err"] = rel_err * ds["T_z_mean"]
    ds["theta"] = ds["T_xy_mean"] / ds["T_z_mean"]
    ds["theta_err"] = rel_err * ds["theta"]
    for k, v in p.items():
        ds[k] = ("N", np.full(shape, v))
    for q in FLUXES:
        val = np.ones(shape) if fluxes is None else np.asarray(fluxes[q], float)
        ds[q] = ("N", val)
        ds[q + "_err"] = ("N", 1e-3 * np.abs(val))
    ds["n_collisions_pp"] = ("N", 10.0 * N)
    ds["n_collisions_plate"] = ("N", np.full(shape, 100.0))
    ds["has_run"] = ("N", np.ones(shape, bool) if has_run is None else np.asarray(has_run, bool))
    ds.attrs["drive"] = "triangle"
    return ds


def fake_theory(N, T_xy, T_z, variants=None):
    """A theory file along N (plus singleton dims); ``variants``: {name: (T_xy, T_z)} on the same N."""
    th = xr.Dataset(coords={"N": np.asarray(N, float), "e_w": [0.95]})
    th["T_xy"] = (("N", "e_w"), np.asarray(T_xy, float)[:, None])
    th["T_z"] = (("N", "e_w"), np.asarray(T_z, float)[:, None])
    th["T_xy_kinetic"] = 1.1 * th["T_xy"]
    th["T_z_kinetic"] = 1.1 * th["T_z"]
    if variants:
        names = list(variants)
        th = th.assign_coords(variant=names)
        for i, v in enumerate(("T_xy", "T_z")):
            th[f"{v}_variant"] = (("variant", "N", "e_w"),
                                  np.array([np.asarray(variants[n][i], float) for n in names])[:, :, None])
    return th


def _main_axes(fig):
    return [ax for ax in fig.axes if ax.get_label() != "inset_axes" and ax.get_position().width > 0.3]


# --------------------------------------------------------------------------- axis limits
def test_axis_limits_skip_a_huge_error_bar_and_keep_every_good_point():
    y = np.array([1.1, 1.2, 1.35, 0.95, 1.1, np.nan])
    e = np.array([0.01, 0.02, 0.01, 0.03, 1.4, np.nan])       # the fifth: Q_z at N = 20, e_p = 0.99
    lo, hi = figures.axis_limits(y, e, max_err=0.25, include=(1.0,))
    good = e <= 0.25
    assert lo <= np.min(y[good] - e[good]) and hi >= np.max(y[good] + e[good])
    assert lo > y[4] - e[4] and hi < y[4] + e[4]
    assert hi - lo < 0.6                                       # the outlier's bar is 2.8 long
    assert figures.axis_limits([np.nan], [0.1]) is None


def _fig5_dataset(outlier_value=1.1, outlier_err=1.4):
    """fig5_data on a constructed fig3-like scene (dims e_p, N) whose one point has a huge error."""
    e_p, N = [0.5, 0.9, 0.99], [20.0, 50.0]
    sc = xr.Dataset(coords={"e_p": e_p, "N": N})
    ones = np.ones((3, 2))
    for k, v in {**PHYS, "T_xy_mean": 0.1, "T_z_mean": 0.2, "theta": 0.5}.items():
        if k != "e_p":
            sc[k] = (("e_p", "N"), v * ones)
            sc[k + "_err"] = 0.01 * sc[k]
    sc["has_run"] = (("e_p", "N"), ones.astype(bool))
    rng = np.random.default_rng(1)
    for q in FLUXES:
        sc[q] = (("e_p", "N"), 1.0 + 0.3 * rng.random((3, 2)))
        sc[q + "_err"] = 0.01 * sc[q]
    sc["Q_z"][2, 0] = outlier_value
    sc["Q_z_err"][2, 0] = outlier_err
    d = figures.fig5_data([sc], ["fig3"], lambda T_xy, T_z, **k: {q: 1.0 for q in FLUXES})
    return d


def test_fig5_axis_stays_on_the_well_measured_points():
    d = _fig5_dataset()
    y = np.concatenate([d[f"fig3_{q}_ratio"].values for q in FLUXES])
    e = np.concatenate([d[f"fig3_{q}_ratio_err"].values for q in FLUXES])
    fig = figures.plot_fig5(d)
    lo, hi = fig.axes[0].get_ylim()
    plt.close(fig)
    good = e < 0.25
    assert good.sum() == len(y) - 1
    assert lo <= np.min(y[good] - e[good]) and hi >= np.max(y[good] + e[good])
    assert hi < 1.1 + 1.4 and lo > 1.1 - 1.4                 # the huge bar is clipped


def test_fig5_off_scale_point_is_drawn_at_the_edge():
    d = _fig5_dataset(outlier_value=4.0, outlier_err=3.0)
    fig = figures.plot_fig5(d)
    ax = fig.axes[0]
    lo, hi = ax.get_ylim()
    edge = [ln for ln in ax.get_lines()
            if ln.get_marker() == figures.OFF_SCALE_MARKERS[0] and np.allclose(ln.get_ydata(), hi)]
    notes = [ax.get_title()]
    plt.close(fig)
    assert hi < 4.0
    assert len(edge) == 1 and np.allclose(edge[0].get_xdata(), [0.99])
    assert any("off scale" in t for t in notes)


# --------------------------------------------------------------------------- Fig. 4
N_MD = [5, 10, 20, 50, 100, 200]
N_TH = np.geomspace(2, 400, 40)


def _fig4(variants=None):
    T_z_md = 1.5 * (5.0 / np.asarray(N_MD)) ** 0.5
    T_xy_md = 0.05 + 0.1 * np.asarray(N_MD) / (np.asarray(N_MD) + 20.0)
    T_z_th = 5.5 * (2.0 / N_TH) ** 0.6                         # 5.5 at N = 2, as the printed model
    T_xy_th = 0.05 + 0.12 * N_TH / (N_TH + 20.0)
    v = None
    if variants:
        v = {"paper": (T_xy_th, T_z_th), "kinetic": (1.1 * T_xy_th, 1.1 * T_z_th),
             "corrected": (1.05 * T_xy_th, 0.8 * T_z_th)}
    return figures.fig4_data(fake_scene(N_MD, T_xy_md, T_z_md), fake_theory(N_TH, T_xy_th, T_z_th, v))


def test_fig4_main_axes_cover_the_md_not_the_small_N_theory():
    d = _fig4()
    fig = figures.plot_fig4(d)
    ax = fig.axes[0]
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    ins = ax.child_axes
    plt.close(fig)
    top = max(float((d["T_z_md"] + d["T_z_md_err"]).max()), float((d["T_xy_md"] + d["T_xy_md_err"]).max()))
    assert y0 == 0.0 and top <= y1 < 0.5 * float(d["T_z_theory"].max())
    assert x0 == 0.0 and 200 <= x1 < 0.6 * float(d["N_theory"].max())
    # the inset keeps the full range in log-log
    assert len(ins) == 1 and ins[0].get_xscale() == "log" and ins[0].get_yscale() == "log"
    assert ins[0].get_ylim()[1] >= float(d["T_z_theory"].max())


def test_fig4_corrected_line_set_added_and_printed_series_unchanged():
    plain, with_variants = _fig4(), _fig4(variants=True)
    for name in plain.data_vars:
        np.testing.assert_array_equal(plain[name].values, with_variants[name].values)
    assert "T_z_corrected_theory" not in plain
    np.testing.assert_allclose(with_variants["T_z_corrected_theory"], 0.8 * plain["T_z_theory"])
    np.testing.assert_allclose(with_variants["T_xy_corrected_theory_at_md"], 1.05 * plain["T_xy_theory_at_md"])
    fig = figures.plot_fig4(with_variants)
    dashed = [ln for ln in fig.axes[0].get_lines() if ln.get_linestyle() == "--" and len(ln.get_xdata()) == len(N_TH)]
    plt.close(fig)
    assert len(dashed) == 2


# --------------------------------------------------------------------------- Fig. 6 (ablation)
CORR = {"plate_flux": "eq. (13) times sqrt(2)", "wall_area": "accessible area (L - 2 r_p)^2"}
FACTOR = {"plate_flux": ("Q_in", 1.3), "wall_area": ("Q_w", 1.1)}   # what each fake correction multiplies


def fake_fluxes(calls):
    def fluxes(T_xy, T_z, N, r_p, L, e_p, e_w, drive, a, f, g=9.81, model="paper", corrections=None):
        calls.append((model, None if corrections is None else tuple(corrections)))
        q = {"Q_in": N * T_z, "Q_pp": N ** 2 * T_xy, "Q_w": N * T_xy, "Q_z": N ** 2 * T_z}
        if model == "corrected":
            for c in (CORR if corrections is None else corrections):
                k, fac = FACTOR[c]
                q[k] *= fac
        return q
    return fluxes


def _fig6():
    N = np.array([20.0, 50.0, 100.0])
    T_xy, T_z = np.array([0.13, 0.16, 0.15]), np.array([0.7, 0.4, 0.3])
    md = {"Q_in": 1.3 * N * T_z, "Q_pp": N ** 2 * T_xy, "Q_w": 1.1 * N * T_xy, "Q_z": 0.95 * N ** 2 * T_z}
    sc = fake_scene(np.append(N, 200.0), np.append(T_xy, 0.1), np.append(T_z, 0.2),
                    fluxes={q: np.append(v, 1.0) for q, v in md.items()}, has_run=[1, 1, 1, 0])
    th_N = np.union1d(np.geomspace(2, 400, 60), N)               # the MD N on the grid: exact values
    Txy_th, Tz_th = np.interp(th_N, N, T_xy), np.interp(th_N, N, T_z)
    th = fake_theory(th_N, 0.9 * Txy_th, 0.8 * Tz_th,
                     {"paper": (0.9 * Txy_th, 0.8 * Tz_th), "kinetic": (Txy_th, 0.9 * Tz_th),
                      "corrected": (1.02 * Txy_th, 0.97 * Tz_th)})
    calls = []
    return figures.fig6_data(sc, th, fake_fluxes(calls), CORR), calls


def test_fig6_ablation_steps_and_ratios():
    from granular.corrections import CORRECTIONS, ablation_names
    assert [s for s, _ in figures.ablation_steps(CORRECTIONS)][1:] == ablation_names(CORRECTIONS)   # the same names
    d, calls = _fig6()
    assert list(d["step"].values) == ["paper", "paper+plate_flux", "paper+plate_flux+wall_area"]
    assert list(d["N"].values) == [20.0, 50.0, 100.0]          # the point without a run is left out
    assert ("paper", None) in calls and ("corrected", ("plate_flux",)) in calls
    assert ("corrected", ("plate_flux", "wall_area")) in calls
    np.testing.assert_allclose(d["Q_in_ratio"].sel(step="paper"), 1.3)
    np.testing.assert_allclose(d["Q_in_ratio"].sel(step="paper+plate_flux"), 1.0)
    np.testing.assert_allclose(d["Q_w_ratio"].sel(step="paper+plate_flux"), 1.1)
    np.testing.assert_allclose(d["Q_w_ratio"].sel(step="paper+plate_flux+wall_area"), 1.0)
    np.testing.assert_allclose(d["Q_z_ratio"], 0.95)
    assert list(d["step_added"].values)[1:] == list(CORR.values())
    assert (d["Q_in_ratio_err"] > 0).all()


def test_fig6_temperature_deviations_of_each_model():
    d, _ = _fig6()
    assert list(d["model"].values) == ["paper", "kinetic", "corrected"]
    np.testing.assert_allclose(d["T_xy_dev"].sel(model="corrected"), 0.02, atol=1e-12)
    np.testing.assert_allclose(d["T_z_dev"].sel(model="paper"), -0.2, atol=1e-12)
    np.testing.assert_allclose(d["T_z_dev_err"].sel(model="corrected"), 0.97 * 0.01, rtol=1e-9)
    fig = figures.plot_fig6(d)
    n_axes = len(fig.axes)
    plt.close(fig)
    assert n_axes == 6


def test_fig6_without_theory_variants_falls_back_to_paper_and_kinetic():
    d, _ = _fig6()
    sc = fake_scene([20, 50], [0.13, 0.16], [0.7, 0.4])
    th = fake_theory(N_TH, np.full(N_TH.size, 0.13), np.full(N_TH.size, 0.35))
    d = figures.fig6_data(sc, th, fake_fluxes([]), CORR)
    assert list(d["model"].values) == ["paper", "kinetic"]
    np.testing.assert_allclose(d["T_z_dev"].sel(model="paper"), [0.35 / 0.7 - 1, 0.35 / 0.4 - 1])


def test_fig6_with_the_real_theory_last_step_is_the_corrected_model():
    from granular import theory
    if not hasattr(theory, "CORRECTIONS"):
        pytest.skip("granular.theory.CORRECTIONS not there yet")
    sc = fake_scene([20, 100], [0.13, 0.16], [0.7, 0.3])
    sc["Q_in"][:] = [2.0, 3.0]
    d = figures.fig6_data(sc, fake_theory(N_TH, np.full(N_TH.size, 0.1), np.full(N_TH.size, 0.3)),
                          theory.fluxes, theory.CORRECTIONS)
    assert d.sizes["step"] == len(theory.CORRECTIONS) + 1
    for j, N in enumerate([20, 100]):
        q = theory.fluxes(float(sc["T_xy_mean"][j]), float(sc["T_z_mean"][j]), N=N, drive="triangle",
                          model="corrected", **PHYS)
        p = theory.fluxes(float(sc["T_xy_mean"][j]), float(sc["T_z_mean"][j]), N=N, drive="triangle", **PHYS)
        assert float(d["Q_in_ratio"].isel(step=-1, N=j)) == pytest.approx(float(sc["Q_in"][j]) / q["Q_in"], rel=1e-12)
        assert float(d["Q_in_ratio"].isel(step=0, N=j)) == pytest.approx(float(sc["Q_in"][j]) / p["Q_in"], rel=1e-12)


# --------------------------------------------------------------------------- validity map
def test_validity_map_deviations_per_point_and_model(tmp_path):
    a = fake_scene([20, 50, 100], [0.1, 0.15, 0.12], [0.5, 0.4, 0.3], has_run=[1, 1, 0])
    a["n_collisions_pp"][0] = 50.0                            # 2 * 50 / 100 = 1 pair collision per plate hit
    b = fake_scene([20, 200], [0.08, 0.1], [0.3, 0.2], e_p=0.8, e_w=0.8)
    ta = fake_theory([20, 50, 100], [0.09, 0.15, 0.2], [0.4, 0.44, 0.3],
                     {"paper": ([0.09, 0.15, 0.2], [0.4, 0.44, 0.3]), "kinetic": ([0.3, 0.16, 0.2], [0.5, 0.5, 0.3]),
                      "corrected": ([0.1, 0.147, 0.2], [0.51, 0.4, 0.3])})
    tb = fake_theory([20, 200], [0.08, 0.09], [0.33, 0.2])   # no variants: paper and kinetic only
    d = figures.validity_data([a, b], [ta, tb], ["validity_a", "validity_b"])
    assert d.sizes["point"] == 4
    assert list(d["scene"].values) == ["validity_a", "validity_a", "validity_b", "validity_b"]
    np.testing.assert_allclose(d["T_xy_dev"].sel(model="paper").values, [-0.1, 0.0, 0.0, -0.1], atol=1e-12)
    np.testing.assert_allclose(d["T_z_dev"].sel(model="corrected").values[:2], [0.02, 0.0], atol=1e-12)
    np.testing.assert_allclose(d["T_z_dev"].sel(model="kinetic").values[2:], [0.21, 0.1], atol=1e-12)
    assert np.isnan(d["T_z_dev"].sel(model="corrected").values[2:]).all()
    np.testing.assert_allclose(d["pp_per_plate"], [1.0, 10.0, 4.0, 40.0])
    np.testing.assert_allclose(d["e_p"], [0.95, 0.95, 0.8, 0.8])
    fig = figures.plot_validity(d)
    ax = fig.axes[0]
    centres = {round(p.get_x() + p.get_width() / 2, 6) for p in ax.patches}
    lo, hi = ax.get_ylim()
    arrows = [ln for ln in ax.get_lines() if ln.get_marker() == figures.OFF_SCALE_MARKERS[0]]
    plt.close(fig)
    assert float(d["T_xy_dev"].sel(model="kinetic")[0]) == pytest.approx(2.0)
    assert 5.0 <= hi < 100.0 and len(arrows) == 1             # +200 % is an arrow at the edge, not the axis
    assert len(fig.axes) == 2
    assert {c for c in centres if c == int(c)} == {0.0}       # only the Knudsen point is shaded
    figures.save(d, tmp_path / "v.pdf", tmp_path / "v.png", tmp_path / "v.nc", figures.plot_validity)
    with xr.open_dataset(tmp_path / "v.nc") as back:
        np.testing.assert_allclose(back["T_xy_dev"], d["T_xy_dev"])
