"""Code fingerprints (granular.fingerprint): comments, docstrings and formatting do not count; an
edited function changes the fingerprint of exactly the code that imports it; a misspelt module fails."""
import textwrap
from pathlib import Path

import pytest

from granular import fingerprint as fp

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


@pytest.fixture
def pkg(tmp_path, monkeypatch):
    """A throw-away ``granular`` package: a imports b (lazily, inside a function); c stands alone."""
    d = tmp_path / "granular"
    d.mkdir()
    files = {
        "__init__.py": '"""pkg"""\nVERSION = 1\n',
        "a.py": '"""module a"""\n\ndef fa(x):\n    from .b import fb\n    return fb(x) + 1\n',
        "b.py": "def fb(x):\n    return 2 * x  # doubled\n",
        "c.py": "def fc():\n    return 3\n",
        "m.py": textwrap.dedent('''\
            K = 5

            def helper1():
                from . import b
                return K

            def helper2():
                from . import c
                return 7

            def f1():
                return helper1()

            def f2():
                return helper2()

            REGISTRY = {"f1": f1, "f2": f2}

            def runner():
                return REGISTRY
            '''),
    }
    for name, text in files.items():
        (d / name).write_text(text)
    (tmp_path / "s.py").write_text("from granular.a import fa\nprint(fa(1))\n")
    monkeypatch.setattr(fp, "PACKAGE_DIR", d)
    return tmp_path


def edit(path, old, new):
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))


@pytest.mark.unit
def test_closure_follows_lazy_imports(pkg):
    assert fp.closure(["granular.a"]) == ["granular", "granular.a", "granular.b"]
    assert fp.closure(["granular.c"]) == ["granular", "granular.c"]


@pytest.mark.unit
def test_comments_docstrings_and_formatting_do_not_count(pkg):
    s = pkg / "s.py"
    before = fp.fingerprint(s)
    edit(pkg / "granular/b.py", "# doubled", "# twice, a longer comment")
    edit(pkg / "granular/a.py", '"""module a"""', '"""module a, documented at length\n\nmore text"""')
    edit(pkg / "granular/a.py", "return fb(x) + 1", "return (fb(x)\n            + 1)")
    edit(s, "print(fa(1))", "print(fa(1))   # the script's own comment")
    assert fp.fingerprint(s) == before


@pytest.mark.unit
def test_an_edited_function_changes_only_its_dependants(pkg):
    s = pkg / "s.py"
    before_s, before_c = fp.fingerprint(s), fp.fingerprint("c")
    edit(pkg / "granular/b.py", "2 * x", "3 * x")
    assert fp.fingerprint(s) != before_s          # s imports a, a imports b
    assert fp.fingerprint("c") == before_c        # c does not import b
    edit(pkg / "granular/c.py", "return 3", "return 4")
    assert fp.fingerprint("c") != before_c


@pytest.mark.unit
@pytest.mark.parametrize("line", ["from granular import enigne\n", "from granular.enigne import run\n",
                                  "import granular.enigne\n"])
def test_a_misspelt_module_fails_loudly(pkg, line):
    (pkg / "bad.py").write_text(line)
    with pytest.raises(fp.FingerprintError, match="enigne"):
        fp.fingerprint(pkg / "bad.py")


@pytest.mark.unit
def test_a_misspelt_relative_import_inside_the_package_fails(pkg):
    edit(pkg / "granular/a.py", "from .b import fb", "from .bb import fb")
    with pytest.raises(fp.FingerprintError, match="bb"):
        fp.fingerprint(pkg / "s.py")
    with pytest.raises(fp.FingerprintError):
        fp.fingerprint("nosuchmodule")


@pytest.mark.unit
def test_function_fingerprint_covers_what_the_function_uses(pkg):
    f1, f2 = fp.function_fingerprint("m", "f1"), fp.function_fingerprint("m", "f2")
    assert fp.function_modules("m", "f1") == ["granular", "granular.b"]
    assert fp.function_modules("m", "f2") == ["granular", "granular.c"]
    edit(pkg / "granular/m.py", "return 7", "return 8")        # helper2: only f2 uses it
    assert fp.function_fingerprint("m", "f1") == f1 and fp.function_fingerprint("m", "f2") != f2
    edit(pkg / "granular/m.py", "K = 5", "K = 6")              # a constant helper1 reads
    assert fp.function_fingerprint("m", "f1") != f1
    edit(pkg / "granular/b.py", "2 * x", "5 * x")              # a module helper1 imports
    f1 = fp.function_fingerprint("m", "f1")
    edit(pkg / "granular/b.py", "5 * x", "6 * x")
    assert fp.function_fingerprint("m", "f1") != f1
    runner = fp.function_fingerprint("m", "runner", exclude=("REGISTRY",))
    edit(pkg / "granular/m.py", "return 8", "return 9")
    assert fp.function_fingerprint("m", "runner", exclude=("REGISTRY",)) == runner
    assert fp.function_fingerprint("m", "runner") != runner     # without exclude, the registry's cases count
    with pytest.raises(fp.FingerprintError, match="no top-level"):
        fp.function_fingerprint("m", "nope")


def _modules(script):
    return {m.split(".")[-1] for m in fp.script_modules(SCRIPTS / script)}   # what its fingerprint covers


@pytest.mark.slow
def test_the_real_rules_import_what_they_should():
    """The simulations do not depend on the theory, the plots of Figs. 1-4 neither; Fig. 5 and the
    summary do. (A change here changes which jobs an edit reruns: check it is meant.)"""
    assert _modules("simulate.py") == {"granular", "engine", "io", "params", "run", "stats"}
    assert _modules("numba_cache.py") <= {"granular", "engine", "io", "params", "run", "stats"}
    assert not {m for m in _modules("aggregate.py") if m.startswith("fig")}
    assert "theory" not in _modules("plot_fig1.py") | _modules("plot_fig2.py") | _modules("aggregate.py")
    assert "theory" in _modules("plot_fig5.py") and "theory" in _modules("summary.py")
    assert "engine" not in _modules("theory.py")
    from granular import stability
    for case, spec in stability.CASES.items():
        mods = {m.split(".")[-1] for m in fp.function_modules(spec["fn"].__module__, spec["fn"].__name__)}
        if case.startswith("theory_"):
            assert "engine" not in mods, case
        if case in ("long_elastic", "tall_flight_static", "collapse_hcs_ep0.5", "grazing_hf"):
            assert "theory" not in mods, case


@pytest.mark.unit
def test_a_script_covers_the_sibling_modules_it_imports(pkg):
    """An entry script's helper next to it (scripts/_helpers.py) is part of the script's fingerprint."""
    (pkg / "_helpers.py").write_text("def save(x):\n    return x\n")
    (pkg / "s2.py").write_text("from _helpers import save\nfrom granular.c import fc\nsave(fc())\n")
    before, c_only = fp.fingerprint(pkg / "s2.py"), fp.fingerprint("c")
    edit(pkg / "_helpers.py", "return x", "return x  # a comment")
    assert fp.fingerprint(pkg / "s2.py") == before
    edit(pkg / "_helpers.py", "return x", "return 2 * x")
    assert fp.fingerprint(pkg / "s2.py") != before and fp.fingerprint("c") == c_only
