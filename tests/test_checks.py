"""The one check model (granular.checks): statuses, the three-level verdict, the plate-contact
checks, and the text generated from checks. Every rule is driven to each of its outcomes."""
import math

import numpy as np
import pytest

from granular import checks as CK

pytestmark = pytest.mark.unit


def test_status_of_each_op_and_nan():
    cs = [CK.check("a", 0.005, 0.01, err=0.001), CK.check("b", -0.02, 0.01, err=0.001),
          CK.check("c", 0.005, 0.01, err=0.02), CK.check("d", 0.5, 1e-3, op=">="), CK.check("e", 3, 0, op="<="),
          CK.check("f", 1e-9, 1e-3, op="info"), CK.check("g", math.nan, 1.0, op="<=")]
    assert [CK.status(c) for c in cs] == ["pass", "FAIL", "inconclusive", "pass", "FAIL", "info", "FAIL"]
    assert cs[5]["kind"] == "info"
    with pytest.raises(ValueError):
        CK.check("x", 1, 1, op="==")
    with pytest.raises(ValueError):
        CK.check("x", 1, 1, kind="vibes")


def test_all_pass_needs_a_judged_check():
    ok = CK.check("a", 0, 1)
    assert CK.all_pass([ok, CK.check("i", 9, 0, op="info")])
    assert not CK.all_pass([CK.check("i", 0, 0, op="info")])          # info alone proves nothing
    assert not CK.all_pass([])
    assert not CK.all_pass([ok, CK.check("b", 2, 1)])


def test_expected_text_is_generated_from_the_checks():
    cs = [CK.check("rate / Enskog - 1", 0.001, 0.03), CK.check("plate_fix", 0, 0, op="<=", unit="count",
                                                                  kind="bookkeeping"),
          CK.check("theta vs model", 0.2, 0, op="info")]
    t = CK.expected_text(cs)
    assert t == "rate / Enskog - 1 |x| <= 0.03; plate_fix <= 0 [bookkeeping]; theta vs model (reported)"
    assert CK.failed_text(cs) == ""
    assert "FAIL: x = 2" in CK.failed_text([CK.check("x", 2, 1)])


def test_checks_dataset_round_trip_keeps_kind():
    cs = [CK.check("a", 1, 2, kind="bookkeeping"), CK.check("b", 1, 0, op="info"), CK.check("c", 3, 2)]
    back = CK.read_checks(CK.checks_dataset(cs))
    assert [c["kind"] for c in back] == ["bookkeeping", "info", "physics"]
    assert [CK.status(c) for c in back] == [CK.status(c) for c in cs]


# ---------------------------------------------------------------- the three-level verdict
@pytest.mark.parametrize("md,err,model,level", [
    (1.02, 0.01, 1.0, CK.AGREE),                 # 2 sigma, 2 %
    (1.03, 0.001, 1.0, CK.WITHIN_ACCURACY),      # 30 sigma, 3 % <= 5 %
    (0.97, 0.001, 1.0, CK.WITHIN_ACCURACY),      # the same below
    (1.10, 0.001, 1.0, CK.DISAGREE),             # 100 sigma, 10 %
    (1.10, 0.05, 1.0, CK.AGREE),                 # 2 sigma: big but not significant
    (math.nan, 0.01, 1.0, CK.DISAGREE),          # a NaN never agrees
    (1.0, math.nan, 1.0, CK.DISAGREE),
    (1.0, 0.01, math.inf, CK.DISAGREE),
])
def test_verdict_levels(md, err, model, level):
    v = CK.verdict(md, err, model, rel_tol=0.05, n_sigma=3.0)
    assert v["level"] == level, v


def test_verdict_reports_significance_and_size_separately():
    v = CK.verdict(0.415, 0.0008, 0.4028, 0.05)        # the Fig. 3 N = 50, e_p = 0.5 point
    assert v["sigma"] == pytest.approx(15.25) and v["rel"] == pytest.approx(0.0122 / 0.4028)
    assert v["level"] == CK.WITHIN_ACCURACY
    # the old rule "within 3 sigma OR within 5 %" called it plain agreement; a 6 % error is now caught
    assert CK.verdict(0.4028 * 1.06, 0.0008, 0.4028, 0.05)["level"] == CK.DISAGREE


def test_combined_verdict_is_the_worst_point():
    assert CK.combine_verdicts([CK.AGREE] * 19 + [CK.WITHIN_ACCURACY]) == CK.WITHIN_ACCURACY
    assert CK.combine_verdicts([CK.AGREE] * 19 + [CK.DISAGREE]) == CK.DISAGREE     # no 80 % rule
    assert CK.combine_verdicts([CK.AGREE, CK.AGREE]) == CK.AGREE
    assert CK.combine_verdicts([]) is None


def test_difference_verdict():
    # equal deviations at two N: agree; a 2 % shift of 15 sigma: significant, within 5 %; 8 %: disagree
    assert CK.difference_verdict(0.002, 0.004, 0.004, 0.001, 0.4, 0.05)["level"] == CK.AGREE
    v = CK.difference_verdict(0.002, 0.0005, 0.010, 0.0003, 0.4, 0.05)
    assert v["level"] == CK.WITHIN_ACCURACY and v["rel"] == pytest.approx(0.02) and v["sigma"] > 10
    assert CK.difference_verdict(0.0, 0.0005, 0.032, 0.0003, 0.4, 0.05)["level"] == CK.DISAGREE


# ---------------------------------------------------------------- plate contact
def test_plate_contact_checks_pass_round_off_and_flag_bad_values():
    scale = 0.05
    assert CK.snap_bound(scale, 1e-15) == pytest.approx(1e-15 + 16 * CK.EPS * scale)
    good = CK.plate_contact_checks("p", 2 * CK.EPS * scale, 0, scale, floor=0.0)
    assert [CK.status(c) for c in good] == ["pass", "pass"]
    # a search at its cap, or a snap of 1e-12 m (far above 16 ulps of 5 cm, 1.8e-16 m), of either sign
    assert CK.status(CK.plate_contact_checks("p", 0.0, 1, scale, floor=0.0)[0]) == "FAIL"
    for snap in (1e-12, -1e-12):          # 1000 x the engine's 1e-15 m contact criterion, either sign
        assert CK.status(CK.plate_contact_checks("p", snap, 0, scale, floor=0.0)[1]) == "FAIL"
        assert CK.status(CK.plate_contact_checks("p", snap, 0, scale, floor=1e-15)[1]) == "FAIL"
    # an engine that does not record them cannot pass
    assert [CK.status(c) for c in CK.plate_contact_checks("p", None, None, scale, 0.0)] == ["FAIL", "FAIL"]


def test_checks_does_not_import_the_engine():
    """granular.checks is used by the theory cases: an engine import would tie their fingerprints
    to the engine (granular.fingerprint works per module, lazy imports included)."""
    from granular import fingerprint as fp
    assert {m.split(".")[-1] for m in fp.closure(["granular.checks"])} == {"granular", "checks"}
    assert CK.snap_bound(1.0) == pytest.approx(16 * np.finfo(float).eps)
