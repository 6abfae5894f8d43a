"""The public API's docstrings: every object of ``adaptquad.__all__`` (but ``__version__`` and
the ``plots`` module) and every function of ``adaptquad.plots.__all__`` has a numpydoc
docstring with the sections it needs and an Examples section, and the examples run.

One test per object runs its doctests (``doctest``, ELLIPSIS and NORMALIZE_WHITESPACE) and
fails with doctest's report; the public methods and properties of the API's classes whose
docstrings hold examples get a test each too. The sections are read with
``numpydoc.docscrape`` (a plain parse of the section headers when numpydoc is missing).
"""

from __future__ import annotations

import dataclasses
import doctest
import inspect
import re
import warnings

import matplotlib

matplotlib.use("Agg")  # the plot examples draw headless

import pytest  # noqa: E402

import adaptquad as aq  # noqa: E402
from adaptquad import plots  # noqa: E402

try:
    from numpydoc.docscrape import ClassDoc, FunctionDoc
except ImportError:  # pragma: no cover - numpydoc is in the test extra
    ClassDoc = FunctionDoc = None

OPTIONS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
# the public methods the brief documents with examples (the other public members may be brief)
METHODS_WITH_EXAMPLES = {"Scenario": ("replace", "to_dict", "settling_tolerances",
                                      "controller_gains")}


def _api_objects() -> list[tuple[str, object]]:
    names = [n for n in aq.__all__ if n not in ("__version__", "plots")]
    out = [(f"adaptquad.{n}", getattr(aq, n)) for n in names]
    out += [(f"adaptquad.plots.{n}", getattr(plots, n)) for n in plots.__all__]
    return out


def _members(cls) -> list[tuple[str, object]]:
    """The public methods and properties a class defines itself (functions for properties)."""
    out = []
    for name, member in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(member, property):
            member = member.fget
        elif isinstance(member, staticmethod | classmethod):
            member = member.__func__
        if inspect.isfunction(member):
            out.append((name, member))
    return out


OBJECTS = _api_objects()
METHODS = [(f"{qual}.{name}", member) for qual, obj in OBJECTS if inspect.isclass(obj)
           for name, member in _members(obj) if ">>>" in (member.__doc__ or "")]


def _run_doctests(name: str, obj) -> int:
    """Run the doctests of ``obj``'s own docstring; fail with doctest's report. Returns the
    number of examples run."""
    finder = doctest.DocTestFinder(recurse=False)
    runner = doctest.DocTestRunner(optionflags=OPTIONS, verbose=False)
    report: list[str] = []
    attempted = 0
    for test in finder.find(obj, name, module=False, globs={}):
        result = runner.run(test, out=report.append, clear_globs=True)
        attempted += result.attempted
    if runner.failures:
        pytest.fail(f"{runner.failures} doctest failure(s) in {name}:\n" + "".join(report),
                    pytrace=False)
    return attempted


@pytest.mark.parametrize("name, obj", OBJECTS, ids=[n for n, _ in OBJECTS])
def test_doctests(name, obj):
    assert _run_doctests(name, obj) > 0, f"{name} has no examples to run"


@pytest.mark.parametrize("name, obj", METHODS, ids=[n for n, _ in METHODS])
def test_method_doctests(name, obj):
    assert _run_doctests(name, obj) > 0


# ---------------------------------------------------------------------------------- sections
def _plain_sections(doc: str) -> dict[str, str]:
    """Section name -> body, by numpydoc's header rule (a title underlined with dashes)."""
    lines = inspect.cleandoc(doc).splitlines()
    heads = [i for i in range(len(lines) - 1) if lines[i].strip()
             and re.fullmatch(r"-{3,}", lines[i + 1].strip())
             and len(lines[i + 1].strip()) == len(lines[i].strip())]
    out = {}
    for k, i in enumerate(heads):
        end = heads[k + 1] if k + 1 < len(heads) else len(lines)
        out[lines[i].strip()] = "\n".join(lines[i + 2:end])
    return out


def _entry_names(entries) -> set[str]:
    """The names an entry list documents (``"a, b : float"`` documents a and b)."""
    names = set()
    for entry in entries:
        names.update(n.strip().lstrip("*") for n in entry.name.split(","))
    return names


def _sections(obj) -> dict:
    """Section -> content: numpydoc's parse (its warnings are failures), else a plain one."""
    if FunctionDoc is None:
        return _plain_sections(obj.__doc__)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        if inspect.isclass(obj):
            return ClassDoc(obj, config={"show_class_members": False})
        return FunctionDoc(obj)


def _signature_names(obj) -> set[str]:
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):  # pragma: no cover - builtins
        return set()
    return {p.name for p in sig.parameters.values() if p.name not in ("self", "cls")}


def _check_sections(name: str, obj, *, require_params: bool = True) -> None:
    doc = obj.__doc__
    assert doc and doc.strip(), f"{name} has no docstring"
    sec = _sections(obj)
    examples = sec.get("Examples") or ""
    text = "\n".join(examples) if isinstance(examples, list) else examples
    assert ">>>" in text, f"{name}: no Examples section with a >>> line"
    if inspect.isclass(obj):
        assert sec.get("Attributes") or sec.get("Parameters"), \
            f"{name}: a class needs an Attributes or a Parameters section"
        if FunctionDoc is not None and dataclasses.is_dataclass(obj):
            documented = _entry_names(sec["Attributes"]) | _entry_names(sec["Parameters"])
            missing = {f.name for f in dataclasses.fields(obj)} - documented
            assert not missing, f"{name}: fields not documented: {sorted(missing)}"
        elif FunctionDoc is not None and sec.get("Parameters"):
            missing = _signature_names(obj) - _entry_names(sec["Parameters"])
            assert not missing, f"{name}: parameters not documented: {sorted(missing)}"
        return
    params = _signature_names(obj)
    if params and require_params:
        assert sec.get("Parameters"), f"{name}: no Parameters section"
        if FunctionDoc is not None:
            missing = params - _entry_names(sec["Parameters"])
            assert not missing, f"{name}: parameters not documented: {sorted(missing)}"
    assert sec.get("Returns") or sec.get("Yields"), f"{name}: no Returns section"


@pytest.mark.parametrize("name, obj", OBJECTS, ids=[n for n, _ in OBJECTS])
def test_sections(name, obj):
    _check_sections(name, obj)


@pytest.mark.parametrize("cls, method", [(c, m) for c, ms in METHODS_WITH_EXAMPLES.items()
                                         for m in ms])
def test_method_sections(cls, method):
    _check_sections(f"adaptquad.{cls}.{method}", getattr(getattr(aq, cls), method))


@pytest.mark.skipif(FunctionDoc is None, reason="needs numpydoc")
@pytest.mark.parametrize("name, cls", [(n, o) for n, o in OBJECTS if inspect.isclass(o)],
                         ids=[n for n, o in OBJECTS if inspect.isclass(o)])
def test_constructor_parameters(name, cls):
    """A class documents its constructor's parameters in order (the API pages render
    ``__init__``, which has no docstring of its own: numpydoc's validation accepts it only
    when the class's Parameters section matches the signature)."""
    params = [p.name for p in inspect.signature(cls).parameters.values()]
    documented = [n.strip().lstrip("*") for entry in _sections(cls)["Parameters"]
                  for n in entry.name.split(",")]
    assert documented == params


def test_every_object_is_covered():
    """The lists above follow ``__all__`` (a name added there gets its tests)."""
    names = {n for n, _ in OBJECTS}
    assert "adaptquad.load_scenario" in names and "adaptquad.plots.save_figure" in names
    assert len(names) == len(aq.__all__) - 2 + len(plots.__all__)
    assert {n for n, _ in METHODS} >= {f"adaptquad.{c}.{m}" for c, ms
                                        in METHODS_WITH_EXAMPLES.items() for m in ms}
