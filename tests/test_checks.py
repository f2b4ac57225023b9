"""The one check model (granular.checks): statuses, the three-level verdict, the plate-contact
checks, and the text generated from checks. Every rule is driven to each of its outcomes."""
import math

import numpy as np
import pytest

from granular import checks

pytestmark = pytest.mark.unit


def test_status_of_each_op_and_nan():
    cs = [checks.check("a", 0.005, 0.01, err=0.001), checks.check("b", -0.02, 0.01, err=0.001),
          checks.check("c", 0.005, 0.01, err=0.02), checks.check("d", 0.5, 1e-3, op=">="), checks.check("e", 3, 0,
                                                                                                        op="<="),
          checks.check("f", 1e-9, 1e-3, op="info"), checks.check("g", math.nan, 1.0, op="<=")]
    assert [checks.status(c) for c in cs] == ["pass", "FAIL", "inconclusive", "pass", "FAIL", "info", "FAIL"]
    assert cs[5]["kind"] == "info"
    with pytest.raises(ValueError):
        checks.check("x", 1, 1, op="==")
    with pytest.raises(ValueError):
        checks.check("x", 1, 1, kind="vibes")


def test_all_pass_needs_a_judged_check():
    ok = checks.check("a", 0, 1)
    assert checks.all_pass([ok, checks.check("i", 9, 0, op="info")])
    assert not checks.all_pass([checks.check("i", 0, 0, op="info")])          # info alone proves nothing
    assert not checks.all_pass([])
    assert not checks.all_pass([ok, checks.check("b", 2, 1)])


def test_expected_text_is_generated_from_the_checks():
    cs = [checks.check("rate / Enskog - 1", 0.001, 0.03), checks.check("plate_fix", 0, 0, op="<=", unit="count",
                                                                  kind="bookkeeping"),
          checks.check("theta vs model", 0.2, 0, op="info")]
    t = checks.expected_text(cs)
    assert t == "rate / Enskog - 1 |x| <= 0.03; plate_fix <= 0 [bookkeeping]; theta vs model (reported)"
    assert checks.failed_text(cs) == ""
    assert "FAIL: x = 2" in checks.failed_text([checks.check("x", 2, 1)])


def test_checks_dataset_round_trip_keeps_kind():
    cs = [checks.check("a", 1, 2, kind="bookkeeping"), checks.check("b", 1, 0, op="info"), checks.check("c", 3, 2)]
    back = checks.read_checks(checks.checks_dataset(cs))
    assert [c["kind"] for c in back] == ["bookkeeping", "info", "physics"]
    assert [checks.status(c) for c in back] == [checks.status(c) for c in cs]


# ---------------------------------------------------------------- the three-level verdict
@pytest.mark.parametrize("md,err,model,level", [
    (1.02, 0.01, 1.0, checks.AGREE),                 # 2 sigma, 2 %
    (1.03, 0.001, 1.0, checks.WITHIN_ACCURACY),      # 30 sigma, 3 % <= 5 %
    (0.97, 0.001, 1.0, checks.WITHIN_ACCURACY),      # the same below
    (1.10, 0.001, 1.0, checks.DISAGREE),             # 100 sigma, 10 %
    (1.10, 0.05, 1.0, checks.AGREE),                 # 2 sigma: big but not significant
    (math.nan, 0.01, 1.0, checks.DISAGREE),          # a NaN never agrees
    (1.0, math.nan, 1.0, checks.DISAGREE),
    (1.0, 0.01, math.inf, checks.DISAGREE),
])
def test_verdict_levels(md, err, model, level):
    v = checks.verdict(md, err, model, rel_tol=0.05, n_sigma=3.0)
    assert v["level"] == level, v


def test_verdict_reports_significance_and_size_separately():
    v = checks.verdict(0.415, 0.0008, 0.4028, 0.05)        # the Fig. 3 N = 50, e_p = 0.5 point
    assert v["sigma"] == pytest.approx(15.25) and v["rel"] == pytest.approx(0.0122 / 0.4028)
    assert v["level"] == checks.WITHIN_ACCURACY
    # the old rule "within 3 sigma OR within 5 %" called it plain agreement; a 6 % error is now caught
    assert checks.verdict(0.4028 * 1.06, 0.0008, 0.4028, 0.05)["level"] == checks.DISAGREE


def test_combined_verdict_is_the_worst_point():
    assert checks.combine_verdicts([checks.AGREE] * 19 + [checks.WITHIN_ACCURACY]) == checks.WITHIN_ACCURACY
    assert checks.combine_verdicts([checks.AGREE] * 19 + [checks.DISAGREE]) == checks.DISAGREE     # no 80 % rule
    assert checks.combine_verdicts([checks.AGREE, checks.AGREE]) == checks.AGREE
    assert checks.combine_verdicts([]) is None


def test_difference_verdict():
    # equal deviations at two N: agree; a 2 % shift of 15 sigma: significant, within 5 %; 8 %: disagree
    assert checks.difference_verdict(0.002, 0.004, 0.004, 0.001, 0.4, 0.05)["level"] == checks.AGREE
    v = checks.difference_verdict(0.002, 0.0005, 0.010, 0.0003, 0.4, 0.05)
    assert v["level"] == checks.WITHIN_ACCURACY and v["rel"] == pytest.approx(0.02) and v["sigma"] > 10
    assert checks.difference_verdict(0.0, 0.0005, 0.032, 0.0003, 0.4, 0.05)["level"] == checks.DISAGREE


# ---------------------------------------------------------------- plate contact
def test_plate_contact_checks_pass_round_off_and_flag_bad_values():
    scale = 0.05
    assert checks.snap_bound(scale, 1e-15) == pytest.approx(1e-15 + 16 * checks.EPS * scale)
    good = checks.plate_contact_checks("p", 2 * checks.EPS * scale, 0, scale, floor=0.0)
    assert [checks.status(c) for c in good] == ["pass", "pass"]
    # a search at its cap, or a snap of 1e-12 m (far above 16 ulps of 5 cm, 1.8e-16 m), of either sign
    assert checks.status(checks.plate_contact_checks("p", 0.0, 1, scale, floor=0.0)[0]) == "FAIL"
    for snap in (1e-12, -1e-12):          # 1000 x the engine's 1e-15 m contact criterion, either sign
        assert checks.status(checks.plate_contact_checks("p", snap, 0, scale, floor=0.0)[1]) == "FAIL"
        assert checks.status(checks.plate_contact_checks("p", snap, 0, scale, floor=1e-15)[1]) == "FAIL"
    # an engine that does not record them cannot pass
    assert [checks.status(c) for c in checks.plate_contact_checks("p", None, None, scale, 0.0)] == ["FAIL", "FAIL"]


def test_checks_does_not_import_the_engine():
    """granular.checks is used by the theory cases: an engine import would tie their fingerprints
    to the engine (granular.fingerprint works per module, lazy imports included)."""
    from granular import fingerprint as fp
    assert {m.split(".")[-1] for m in fp.closure(["granular.checks"])} == {"granular", "checks"}
    assert checks.snap_bound(1.0) == pytest.approx(16 * np.finfo(float).eps)
