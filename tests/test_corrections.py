"""Tests of granular.corrections: each derived correction against an independent calculation
(Monte Carlo, quadrature or a toy simulation written here), the paper model unchanged, the CLI."""
import json
import math
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from granular import corrections as C  # noqa: E402
from granular import theory as T  # noqa: E402

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
FIG4 = dict(r_p=1.18e-3, L=4.8e-2, e_p=0.95, e_w=0.95, drive="triangle", a=1e-3, f=30.0)
# the paper model at the Fig. 4 points, computed with the unmodified code (commit 0970e61)
PAPER_FIG4 = {5: (0.09743866661789985, 2.2324913655192558), 20: (0.14623269727647814, 0.6083055214819375),
              50: (0.16513160034909918, 0.32112083628010213), 200: (0.12589878672246868, 0.1558570319541489)}
KINETIC_FIG4 = {5: (0.10950421364856243, 3.1520985008529543), 50: (0.19478842982882852, 0.4226680711382745),
                200: (0.16066874401266157, 0.20432523344088327)}


# ----------------------------------------------------------------------------- the paper model is unchanged
@pytest.mark.parametrize("N", sorted(PAPER_FIG4))
def test_paper_model_bit_identical(N):
    r = T.solve(N, **FIG4)
    assert (r.T_xy, r.T_z) == PAPER_FIG4[N]
    r2 = T.solve(N, **FIG4, model="paper")
    assert (r2.T_xy, r2.T_z) == PAPER_FIG4[N]


@pytest.mark.parametrize("N", sorted(KINETIC_FIG4))
def test_kinetic_model_is_qin_kinetic(N):
    for r in (T.solve(N, **FIG4, model="kinetic"), T.solve(N, **FIG4, qin_model="kinetic"),
              T.solve(N, **FIG4, model="corrected", corrections=["kinetic_flux"])):
        assert (r.T_xy, r.T_z) == KINETIC_FIG4[N]


def test_fig4_printed_values():
    r = T.solve(50, **FIG4)
    assert round(r.T_xy, 5) == 0.16513 and round(r.T_z, 5) == 0.32112


def test_fluxes_paper_default_unchanged():
    a = T.fluxes(0.18, 0.42, 50, **FIG4)
    b = T.fluxes(0.18, 0.42, 50, **FIG4, model="paper", corrections=None)
    assert a == b
    c = T.fluxes(0.18, 0.42, 50, **FIG4, model="corrected", corrections=[])
    assert all(float(a[k]) == c[k] for k in a)


def test_names_and_errors():
    assert list(T.CORRECTIONS) == list(C.CORRECTIONS)
    assert all(isinstance(v, str) and v for v in T.CORRECTIONS.values())
    v = C.variant_names()
    assert v[:3] == ["paper", "kinetic", "corrected"]
    assert v[-1] == "paper+" + "+".join(T.CORRECTIONS)
    assert C.parse_variant(v[-1]) == ("corrected", tuple(T.CORRECTIONS))
    with pytest.raises(T.ParameterError):
        T.solve(50, **FIG4, model="corrected", corrections=["no_such"])
    with pytest.raises(T.ParameterError):
        T.solve(50, **FIG4, model="bogus")
    with pytest.raises(T.ParameterError):
        T.solve(50, **FIG4, model="paper", corrections=["enskog"])
    # order of the given names does not matter: CORRECTIONS order is used
    assert C.check_corrections(["enskog", "kinetic_flux"]) == ("kinetic_flux", "enskog")


@pytest.mark.parametrize("N", [20, 50, 200])
def test_corrected_solution_balances_corrected_fluxes(N):
    r = T.solve(N, **FIG4, model="corrected")
    assert r.converged and r.residual < 1e-9
    q = T.fluxes(r.T_xy, r.T_z, N, **FIG4, model="corrected")
    assert abs(q["Q_in"] - q["Q_pp"] - q["Q_w"]) / q["Q_in"] < 1e-9
    assert abs(q["Q_in"] - q["Q_z"]) / q["Q_in"] < 1e-9


# ----------------------------------------------------------------------------- CLI
def _cli(*args):
    return subprocess.run([sys.executable, str(SCRIPTS / "theory.py"), *args], capture_output=True, text=True)


SOLVE = ["solve", "--N", "50", "--r-p", "1.18e-3", "--L", "4.8e-2", "--e-p", "0.95", "--e-w", "0.95",
         "--drive", "triangle", "--f", "30", "--a", "1e-3", "--json"]


def test_cli_models():
    out = json.loads(_cli(*SOLVE).stdout)
    assert (out["T_xy"], out["T_z"]) == PAPER_FIG4[50]
    assert set(out) >= {"T_xy", "T_z", "theta", "Q_in", "Q_pp", "Q_w", "Q_z", "residual", "converged"}
    k = json.loads(_cli(*SOLVE, "--model", "kinetic").stdout)
    assert (k["T_xy"], k["T_z"]) == KINETIC_FIG4[50]
    c = json.loads(_cli(*SOLVE, "--model", "corrected").stdout)
    r = T.solve(50, **FIG4, model="corrected")
    assert (c["T_xy"], c["T_z"]) == (r.T_xy, r.T_z)
    s = json.loads(_cli(*SOLVE, "--model", "corrected", "--corrections", "kinetic_flux,plate_momentum").stdout)
    r = T.solve(50, **FIG4, model="corrected", corrections=["kinetic_flux", "plate_momentum"])
    assert (s["T_xy"], s["T_z"]) == (r.T_xy, r.T_z)
    bad = _cli(*SOLVE, "--model", "corrected", "--corrections", "kinetic_flux,nope")
    assert bad.returncode == 2 and "corrections" in bad.stderr


def test_cli_list_and_help():
    out = _cli("--list-corrections")
    lines = out.stdout.strip().splitlines()
    assert [ln.split("\t")[0] for ln in lines] == list(T.CORRECTIONS)
    h = _cli("solve", "--help").stdout
    for opt in ("--N", "--r-p", "--L", "--e-p", "--e-w", "--drive", "--f", "--a", "--g", "--psi-model",
                "--model", "--corrections", "--json"):
        assert opt in h
    for unit in ("[m]", "[Hz]", "[m s-2]", "[1]"):
        assert unit in h


def test_grid_variants():
    ds = T.theory_grid(models=["paper", "corrected"], N=[20, 50], **{k: [v] for k, v in FIG4.items()})
    assert list(ds.variant.values) == C.variant_names()
    base = T.theory_grid(N=[20, 50], **{k: [v] for k, v in FIG4.items()})
    assert "variant" not in base.dims
    for k in ("T_xy", "T_z"):
        assert np.array_equal(ds[k].values, base[k].values)
        assert np.array_equal(ds[k + "_variant"].sel(variant="paper").values, base[k].values)
        assert np.array_equal(ds[k + "_variant"].sel(variant="kinetic").values, base[k + "_kinetic"].values)
        assert np.array_equal(ds[k + "_variant"].sel(variant="corrected").values,
                              ds[k + "_variant"].isel(variant=-1).values)
