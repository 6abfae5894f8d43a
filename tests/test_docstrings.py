"""The public API's docstrings: every object of ``adaptquad.__all__`` (but ``__version__`` and
the ``plots`` module), every function of ``adaptquad.plots.__all__``, every function and class
of the ``__all__`` of the study-and-tuning modules (:data:`STUDY_MODULES`, the reference page
``docs/api/modules.md``; their constants are skipped by type and documented in the module
docstring instead) and ``adaptquad.objective.tune_scenario`` / ``ScenarioObjective`` has a
numpydoc docstring with the sections it needs and an Examples section, and the examples run.

One test per object runs its doctests (``doctest``, ELLIPSIS and NORMALIZE_WHITESPACE) and
fails with doctest's report; the public methods and properties of the classes whose
docstrings hold examples get a test each too, and every public method and property of the
classes has a docstring. The sections are read with ``numpydoc.docscrape`` (a plain parse of
the section headers when numpydoc is missing).
"""

from __future__ import annotations

import dataclasses
import doctest
import importlib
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
METHODS_WITH_EXAMPLES = {
    "adaptquad.Scenario": ("replace", "to_dict", "settling_tolerances", "controller_gains"),
    "adaptquad.optimizers.Optimizer": ("ask", "tell", "checkpoint"),
    "adaptquad.parallel.Executor": ("map_unordered",),
    "adaptquad.space.SearchSpace": ("to_gains", "to_unit"),
}
# the modules of docs/api/modules.md: every function and class of their __all__ is checked
STUDY_MODULES = ("performance", "montecarlo", "uncertainty", "robust", "tuning", "pso",
                 "optimizers", "space", "parallel", "design")
# and these names of modules whose __all__ is not public reference
STUDY_EXTRA = {"objective": ("tune_scenario", "ScenarioObjective")}


def _module(name: str):
    """``adaptquad.<name>`` as a module (``adaptquad.montecarlo``, as an attribute of the
    package, is the API's function)."""
    return importlib.import_module(f"adaptquad.{name}")


def _is_documented_kind(obj) -> bool:
    """Functions and classes get the checks; plain constants (ints, dicts, tuples) do not."""
    return inspect.isfunction(obj) or inspect.isclass(obj)


def _api_objects() -> list[tuple[str, object]]:
    names = [n for n in aq.__all__ if n not in ("__version__", "plots")]
    out = [(f"adaptquad.{n}", getattr(aq, n)) for n in names]
    out += [(f"adaptquad.plots.{n}", getattr(plots, n)) for n in plots.__all__]
    return out


def _study_objects() -> list[tuple[str, object]]:
    out = []
    for mod_name in STUDY_MODULES:
        mod = _module(mod_name)
        out += [(f"adaptquad.{mod_name}.{n}", getattr(mod, n)) for n in mod.__all__
                if _is_documented_kind(getattr(mod, n))]
    for mod_name, names in STUDY_EXTRA.items():
        mod = _module(mod_name)
        out += [(f"adaptquad.{mod_name}.{n}", getattr(mod, n)) for n in names]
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


OBJECTS = _api_objects() + _study_objects()
CLASSES = [(n, o) for n, o in OBJECTS if inspect.isclass(o)]
MEMBERS = [(f"{qual}.{name}", member) for qual, cls in CLASSES for name, member in _members(cls)]
METHODS = [(n, m) for n, m in MEMBERS if ">>>" in (m.__doc__ or "")]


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
        # (a class whose constructor takes nothing and that holds no state lists its Methods)
        assert sec.get("Attributes") or sec.get("Parameters") \
            or (not _signature_names(obj) and sec.get("Methods")), \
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


def _object(qual: str):
    return dict(OBJECTS)[qual]


@pytest.mark.parametrize("cls, method", [(c, m) for c, ms in METHODS_WITH_EXAMPLES.items()
                                         for m in ms])
def test_method_sections(cls, method):
    _check_sections(f"{cls}.{method}", getattr(_object(cls), method))


@pytest.mark.parametrize("name, member", MEMBERS, ids=[n for n, _ in MEMBERS])
def test_member_docstrings(name, member):
    """Every public method and property a documented class defines has a docstring (the class
    pages list them with their first line)."""
    assert (member.__doc__ or "").strip(), f"{name} has no docstring"


@pytest.mark.skipif(FunctionDoc is None, reason="needs numpydoc")
@pytest.mark.parametrize("name, cls", CLASSES, ids=[n for n, _ in CLASSES])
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
    names = [n for n, _ in OBJECTS]
    assert len(set(names)) == len(names)
    assert "adaptquad.load_scenario" in names and "adaptquad.plots.save_figure" in names
    study = [n for n, _ in _study_objects()]
    assert len(names) == len(aq.__all__) - 2 + len(plots.__all__) + len(study)
    assert {"adaptquad.montecarlo.run_study", "adaptquad.optimizers.CMAES",
            "adaptquad.objective.ScenarioObjective", "adaptquad.design.lqr_gain"} <= set(study)
    expected = sum(len(names) for names in STUDY_EXTRA.values())
    for mod_name in STUDY_MODULES:
        mod = _module(mod_name)
        kinds = [_is_documented_kind(getattr(mod, n)) for n in mod.__all__]
        assert any(kinds), mod_name
        expected += sum(kinds)
    assert len(study) == expected
    assert "adaptquad.montecarlo.CHUNK" not in names  # constants are skipped
    assert {n for n, _ in METHODS} >= {f"{c}.{m}" for c, ms
                                        in METHODS_WITH_EXAMPLES.items() for m in ms}


@pytest.mark.parametrize("mod_name", STUDY_MODULES)
def test_constants_in_module_docstring(mod_name):
    """The constants a study module exports (skipped above) are described in its docstring,
    which the reference page renders."""
    mod = _module(mod_name)
    constants = [n for n in mod.__all__ if not _is_documented_kind(getattr(mod, n))]
    missing = [n for n in constants if f"``{n}" not in (mod.__doc__ or "")]
    assert not missing, f"adaptquad.{mod_name}: constants not described: {missing}"
