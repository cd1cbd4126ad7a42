"""Every public function and class has a numpydoc docstring that documents its parameters.

For every module of ``diagbench``, ``vehicle_models`` and ``observers`` (found
with :func:`pkgutil.walk_packages`) and every name in the module's ``__all__``
that is a function or class *defined in that module* (re-exports and constants
are skipped):

* it has a docstring (for a dataclass, not just the one ``@dataclass`` writes);
* a function documents every parameter except ``self``, ``cls``, ``*args`` and
  ``**kwargs`` in its ``Parameters`` (or ``Other Parameters``) section, and
  documents no parameter it does not have (unless it takes ``**kwargs``);
* a class documents the parameters of ``__init__`` (a dataclass: its init
  fields) in its ``Parameters``, ``Other Parameters`` or ``Attributes`` section;
* a function whose return annotation is present and not ``None`` has a
  ``Returns`` (or ``Yields``) section.

A section is a header line followed by an underline of dashes and ends at the
next header.  An entry is a line at the section's indentation: ``name : type``,
``name1, name2 : type`` or just ``name``.

Each module is one test, which lists all of that module's problems at once.
Modules in :data:`PENDING` are skipped (their docstrings are being rewritten);
the skip reason tells how many problems they still have.  A module that cannot
be imported fails.
"""
from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import inspect
import pkgutil
import re
import sys
import types
from pathlib import Path

import pytest

PACKAGES = ("diagbench", "vehicle_models", "observers")

#: Modules not checked yet (owned by a refactor in progress): remove a module once its
#: docstrings pass; the skip reason says how many problems are left.  Every other
#: module, including a new one, is checked.
PENDING: set[str] = set()

PARAMETER_SECTIONS = ("Parameters", "Other Parameters")
CLASS_SECTIONS = PARAMETER_SECTIONS + ("Attributes",)
RETURN_SECTIONS = ("Returns", "Yields")
_NO_RETURN = (None, type(None), "None", "NoReturn", "typing.NoReturn", "Never", "typing.Never")
_UNDERLINE = re.compile(r"^-{3,}$")


# --------------------------------------------------------------------------- discovery
def _package_dir(name: str) -> Path | None:
    """Folder of package ``name`` found from the file system (imports nothing below the top level)."""
    top, *rest = name.split(".")
    try:
        spec = importlib.util.find_spec(top)
    except Exception:  # noqa: BLE001 - the test of `top` reports the import error
        return None
    for loc in (spec.submodule_search_locations or []) if spec else []:
        d = Path(loc, *rest)
        if (d / "__init__.py").is_file() or (not rest and d.is_dir()):
            return d
    return None


def _modules_in_folder(name: str) -> set[str]:
    """Every module below package ``name``, read from its folder (for packages that fail to import)."""
    d = _package_dir(name)
    out = set()
    for info in pkgutil.iter_modules([str(d)] if d else [], prefix=name + "."):
        out.add(info.name)
        if info.ispkg:
            out |= _modules_in_folder(info.name)
    return out


def discover_modules(packages=PACKAGES) -> list[str]:
    """Names of every module and package under ``packages``.

    :func:`pkgutil.walk_packages` imports each subpackage to look inside it; a
    subpackage that fails to import is still listed, and so are its modules
    (read from its folder), so that their tests fail instead of vanishing.
    """
    names = set()
    for pkg in packages:
        names.add(pkg)
        d = _package_dir(pkg)
        failed: list[str] = []
        for info in pkgutil.walk_packages([str(d)] if d else [], prefix=pkg + ".", onerror=failed.append):
            names.add(info.name)
        for name in failed:
            names |= _modules_in_folder(name)
    return sorted(names)


MODULES = discover_modules()


# --------------------------------------------------------------------------- parsing
def numpydoc_sections(doc: str | None) -> dict[str, list[str]]:
    """Split a docstring into ``{header: body lines}`` (header = a line followed by an underline of dashes)."""
    lines = inspect.cleandoc(doc or "").splitlines()
    sections: dict[str, list[str]] = {}
    current = None
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.strip() and i + 1 < len(lines) and _UNDERLINE.match(lines[i + 1].strip()) \
                and not _UNDERLINE.match(line.strip()):
            current = line.strip()
            sections.setdefault(current, [])
            i += 2
            continue
        if current is not None:
            sections[current].append(line)
        i += 1
    return sections


def documented_names(lines: list[str]) -> tuple[set[str], list[str]]:
    """Names of the entries of one section, and the entry lines that are malformed.

    Entries are the lines at the section's smallest indentation; their description
    lines are indented further.
    """
    indents = [len(ln) - len(ln.lstrip()) for ln in lines if ln.strip()]
    if not indents:
        return set(), []
    base = min(indents)
    names, bad = set(), []
    for ln in lines:
        if not ln.strip() or len(ln) - len(ln.lstrip()) != base:
            continue
        entry = ln.strip()
        if " : " in entry:
            head = entry.split(" : ", 1)[0]
        elif entry.endswith(" :"):
            head = entry[:-2]
        elif ":" in entry:
            bad.append(entry)  # numpydoc needs a space on both sides of the colon
            continue
        else:
            head = entry
        for name in head.split(","):
            name = name.strip().lstrip("*")
            if name.isidentifier():
                names.add(name)
            elif name:
                bad.append(entry)
    return names, bad


def _section_names(sections: dict[str, list[str]], wanted) -> tuple[set[str], list[str]]:
    names, bad = set(), []
    for header in wanted:
        if header in sections:
            n, b = documented_names(sections[header])
            names |= n
            bad += b
    return names, bad


# --------------------------------------------------------------------------- checks
def _dataclass_autodoc(cls) -> str:
    """The docstring ``@dataclass`` gives a class that has none."""
    try:
        sig = str(inspect.signature(cls)).replace(" -> None", "")
    except (TypeError, ValueError):
        sig = ""
    return cls.__name__ + sig


def _has_docstring(obj) -> bool:
    doc = obj.__doc__ if isinstance(obj.__doc__, str) else ""
    if not doc.strip():
        return False
    if inspect.isclass(obj) and dataclasses.is_dataclass(obj) and doc == _dataclass_autodoc(obj):
        return False
    return True


def _signature(obj) -> inspect.Signature | None:
    try:
        return inspect.signature(obj)
    except (TypeError, ValueError):  # builtins without a signature
        return None


def _required(params) -> list[str]:
    return [p.name for p in params
            if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD) and p.name not in ("self", "cls")]


def check_function(name: str, func) -> list[str]:
    """Problems of one function's docstring, as ``"name: ..."`` lines."""
    if not _has_docstring(func):
        return [f"{name}: no docstring"]
    problems = []
    sections = numpydoc_sections(func.__doc__)
    documented, bad = _section_names(sections, PARAMETER_SECTIONS)
    problems += [f"{name}: malformed parameter line {b!r} (expected 'name : type')" for b in bad]
    sig = _signature(func)
    if sig is None:
        return problems
    params = list(sig.parameters.values())
    for p in _required(params):
        if p not in documented:
            problems.append(f"{name}: parameter '{p}' undocumented")
    if not any(p.kind == p.VAR_KEYWORD for p in params):
        known = {p.name for p in params}
        for d in sorted(documented - known):
            problems.append(f"{name}: documents parameter '{d}' that is not in the signature")
    ret = sig.return_annotation
    if ret is not inspect.Signature.empty and ret not in _NO_RETURN \
            and not any(s in sections for s in RETURN_SECTIONS):
        problems.append(f"{name}: returns {ret if isinstance(ret, str) else getattr(ret, '__name__', ret)} "
                        "but has no 'Returns' section")
    return problems


def init_parameters(cls) -> list[str]:
    """Constructor parameters of a class (without ``self``).

    A dataclass's init fields, a named tuple's fields, else the parameters of
    ``__init__`` or, if that is not written in Python (``object.__init__``, a
    builtin exception's), of ``__new__``.
    """
    if dataclasses.is_dataclass(cls):
        return [f.name for f in dataclasses.fields(cls) if f.init]
    if issubclass(cls, tuple) and hasattr(cls, "_fields"):
        return list(cls._fields)
    for ctor in (cls.__init__, cls.__new__):
        if inspect.isfunction(ctor):
            sig = _signature(ctor)
            return [] if sig is None else _required(list(sig.parameters.values())[1:])
    return []


def check_class(name: str, cls) -> list[str]:
    """Problems of one class's docstring, as ``"name: ..."`` lines."""
    if not _has_docstring(cls):
        return [f"{name}: no docstring"]
    sections = numpydoc_sections(cls.__doc__)
    documented, bad = _section_names(sections, CLASS_SECTIONS)
    problems = [f"{name}: malformed parameter line {b!r} (expected 'name : type')" for b in bad]
    for p in init_parameters(cls):
        if p not in documented:
            problems.append(f"{name}: parameter '{p}' undocumented")
    return problems


def check_module(module) -> list[str]:
    """Problems of every function and class in ``module.__all__`` that the module defines."""
    modname = module.__name__
    problems = []
    for attr in getattr(module, "__all__", ()):
        if not hasattr(module, attr):
            problems.append(f"{modname}.{attr}: listed in __all__ but not defined")
            continue
        obj = getattr(module, attr)
        if not (inspect.isfunction(obj) or inspect.isclass(obj)):
            continue  # constants, dicts, tuples, ...
        if getattr(obj, "__module__", None) != modname:
            continue  # re-export, checked where it is defined
        qual = f"{modname}.{attr}"
        problems += check_class(qual, obj) if inspect.isclass(obj) else check_function(qual, obj)
    return problems


def _report(modname: str, problems: list[str]) -> str:
    return f"{len(problems)} docstring problem(s) in {modname}:\n" + "\n".join(f"  {p}" for p in problems)


# --------------------------------------------------------------------------- tests
@pytest.mark.parametrize("modname", MODULES)
def test_public_docstrings(modname):
    if modname in PENDING:
        try:
            pending = importlib.import_module(modname)
        except Exception as err:  # noqa: BLE001 - only for the skip message
            state = f"does not import ({type(err).__name__})"
        else:
            n = len(check_module(pending))
            state = f"{n} problem(s) left" if n else "passes: remove it from PENDING"
        pytest.skip(f"{modname} is PENDING ({state})")
    try:
        module = importlib.import_module(modname)
    except Exception as err:  # noqa: BLE001 - an import failure is a test failure, not a skip
        failure = f"{modname} cannot be imported: {type(err).__name__}: {err}"
    else:
        failure = None
    if failure:
        pytest.fail(failure, pytrace=False)
    problems = check_module(module)
    if problems:
        pytest.fail(_report(modname, problems), pytrace=False)


def test_pending_lists_existing_modules():
    stale = sorted(PENDING - set(MODULES))
    assert not stale, f"PENDING names modules that do not exist (any more): {stale}"


def test_discovery_finds_subpackages():
    assert {"diagbench.core.units", "diagbench.validation.metrics", "vehicle_models.tyres"} <= set(MODULES)


def test_discovery_lists_modules_of_a_package_that_fails_to_import(tmp_path, monkeypatch):
    (tmp_path / "dbtest_pkg" / "sub").mkdir(parents=True)
    (tmp_path / "dbtest_pkg" / "__init__.py").write_text("")
    (tmp_path / "dbtest_pkg" / "ok.py").write_text("")
    (tmp_path / "dbtest_pkg" / "sub" / "__init__.py").write_text("raise ImportError('mid-refactor')\n")
    (tmp_path / "dbtest_pkg" / "sub" / "mod.py").write_text("")
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        found = discover_modules(("dbtest_pkg",))
    finally:
        for name in [m for m in sys.modules if m.split(".")[0] == "dbtest_pkg"]:
            del sys.modules[name]
    assert found == ["dbtest_pkg", "dbtest_pkg.ok", "dbtest_pkg.sub", "dbtest_pkg.sub.mod"]


# --------------------------------------------------------------------------- self-tests of the checker
def _example_missing_param(alpha, beta, *args, gamma=1.0, **kwargs) -> float:
    """Example with an undocumented parameter.

    Parameters
    ----------
    alpha : float
        Documented.
    gamma : float
        Documented.

    Notes
    -----
    beta : float
        Not a parameter entry: it is in the Notes section.
    """
    return alpha


def test_checker_reports_missing_parameter_and_returns():
    problems = check_function("ex", _example_missing_param)
    assert problems == ["ex: parameter 'beta' undocumented", "ex: returns float but has no 'Returns' section"]


_FAKE_SOURCE = '''
import dataclasses
from os.path import join
from typing import NamedTuple

__all__ = ["good", "bad", "Good", "Bad", "Auto", "Pair", "join", "CONST", "missing"]
CONST = {"a": 1}

def good(x, y, z, *args, w=0, **kwargs) -> float:
    """Good.

    Parameters
    ----------
    x, y : float
        Two at once.
    z
        Name only.
    w : int, optional
        Keyword.

    Returns
    -------
    float
    """

def bad(x, old) -> None:
    """Bad.

    Parameters
    ----------
    x: float
        Colon without a space before it.
    gone : int
        No longer a parameter.
    """

class Good:
    """Good.

    Parameters
    ----------
    a : float

    Attributes
    ----------
    b : float
        Set by __init__.
    """
    def __init__(self, a):
        self.b = a

class Bad:
    """Bad (no sections)."""
    def __init__(self, a, *, b=1):
        pass

@dataclasses.dataclass
class Auto:
    a: float
    b: int = dataclasses.field(default=0, init=False)

class Pair(NamedTuple):
    """Pair.

    Attributes
    ----------
    x : float
    """
    x: float
    y: float
'''


def test_checker_on_a_fake_module(monkeypatch):
    mod = types.ModuleType("fake_mod")
    monkeypatch.setitem(sys.modules, "fake_mod", mod)  # @dataclass looks its module up
    exec(compile(_FAKE_SOURCE, "fake_mod.py", "exec"), mod.__dict__)  # noqa: S102 - trusted test source
    assert check_module(mod) == [
        "fake_mod.bad: malformed parameter line 'x: float' (expected 'name : type')",
        "fake_mod.bad: parameter 'x' undocumented",
        "fake_mod.bad: parameter 'old' undocumented",
        "fake_mod.bad: documents parameter 'gone' that is not in the signature",
        "fake_mod.Bad: parameter 'a' undocumented",
        "fake_mod.Bad: parameter 'b' undocumented",
        "fake_mod.Auto: no docstring",
        "fake_mod.Pair: parameter 'y' undocumented",
        "fake_mod.missing: listed in __all__ but not defined",
    ]


def test_section_parsing_stops_at_next_header():
    sections = numpydoc_sections(_example_missing_param.__doc__)
    assert list(sections) == ["Parameters", "Notes"]
    assert documented_names(sections["Parameters"])[0] == {"alpha", "gamma"}
