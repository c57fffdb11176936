"""The recipes of docs/internals.md run against the package as it is.

* every ```python block under the "## Recipes" heading is executed, each in a fresh namespace, and
  must contain its own ``assert``s: a recipe that goes stale (a renamed function, a changed
  signature, a different number) fails here;
* every ``beamjax.<module>.<name>`` written in backticks in the page resolves, every name of the
  table of layers is an attribute of that row's modules (or a method of one of their classes),
  every file path of the repository that the page names exists, and every test module it names is
  a file under tests/.
"""

import importlib
import re
from pathlib import Path

import pytest

ROOT = next(p for p in Path(__file__).resolve().parents if (p / "docs" / "internals.md").exists())
DOC = ROOT / "docs" / "internals.md"
FENCE = re.compile(r"^```python\n(.*?)^```$", re.MULTILINE | re.DOTALL)


def _section(text: str, heading: str) -> str:
    """The text under the level-2 ``heading`` up to the next level-2 heading."""
    lines = text.splitlines(keepends=True)
    start = next(i for i, line in enumerate(lines) if line.rstrip("\n") == heading)
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
    return "".join(lines[start + 1:end])


def _recipes():
    """(title of the ### heading above the block, code) of every python block of the Recipes."""
    body = _section(DOC.read_text(encoding="utf-8"), "## Recipes")
    out = []
    for m in FENCE.finditer(body):
        titles = re.findall(r"^### (.+)$", body[:m.start()], re.MULTILINE)
        out.append((titles[-1] if titles else "recipes", m.group(1)))
    return out


RECIPES = _recipes()


def test_the_recipes_are_there():
    titles = [t for t, _ in RECIPES]
    for title in ("Add a section shape", "Add a joint kind", "Add a load kind", "Add a scene key"):
        assert title in titles, f"docs/internals.md has no example under '### {title}'"
    for title, code in RECIPES:
        assert re.search(r"^\s*assert ", code, re.MULTILINE), f"the example of '{title}' checks nothing"


@pytest.mark.parametrize("code", [c for _, c in RECIPES], ids=[t for t, _ in RECIPES])
def test_recipe_example_runs(code):
    namespace = {"__name__": "internals_recipe"}
    exec(compile(code, str(DOC), "exec"), namespace)


def _resolve(dotted: str):
    """The object named ``beamjax.a.b.c``: the longest importable module prefix, then attributes."""
    parts = dotted.split(".")
    for n in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:n]))
        except ModuleNotFoundError:
            continue
        for attr in parts[n:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(dotted)


def test_names_and_paths_in_the_page_exist():
    text = DOC.read_text(encoding="utf-8")
    names = sorted(set(re.findall(r"`(beamjax(?:\.[A-Za-z_][A-Za-z0-9_]*)+)", text)))
    assert len(names) > 10
    missing = []
    for name in names:
        try:
            _resolve(name)
        except (ImportError, AttributeError):
            missing.append(name)
    assert not missing, f"names in docs/internals.md that the package does not have: {missing}"
    path = r"\b((?:beamjax|tests|docs|examples)/[A-Za-z0-9_/]+\.(?:py|md|toml))"
    paths = sorted(set(re.findall(path, text)))
    assert len(paths) > 10
    gone = [p for p in paths if not (ROOT / p).exists()]
    assert not gone, f"files named in docs/internals.md that do not exist: {gone}"
    tests = sorted(set(re.findall(r"\b(test_[a-z0-9_]+\.py)", text)))
    assert "test_internals_recipes.py" in tests
    absent = [t for t in tests if not any((ROOT / "tests").rglob(t))]
    assert not absent, f"test modules named in docs/internals.md that are not under tests/: {absent}"


SPAN = re.compile(r"`([^`]+)`")
IDENTIFIER = re.compile(r"\.?([A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*)(?=$|[(\[])")


def _row_modules(cell: str) -> list:
    """The modules of a table row: full paths, and bare file names in the folder of the one before."""
    modules, folder = [], "beamjax"
    for span in SPAN.findall(cell):
        if "/" in span:
            folder = span.rsplit("/", 1)[0]
        else:
            span = f"{folder}/{span}"
        modules.append(importlib.import_module(span[:-3].replace("/", ".")))
    return modules


def _has(modules, dotted: str) -> bool:
    first, *rest = dotted.split(".")
    named = [m for m in modules if m.__name__.rsplit(".", 1)[-1] == first]
    if named and rest:  # `parse.entry`: a module of the row, then its attribute
        first, *rest = rest
        modules = named
    owners = [m for m in modules if hasattr(m, first)]
    if not owners:  # a method or property named alone (`stiffness()`, `.Q()`): on a class of the row
        owners = [c for m in modules for c in vars(m).values()
                  if isinstance(c, type) and c.__module__ == m.__name__ and hasattr(c, first)]
        return bool(owners) and not rest
    try:
        obj = getattr(owners[0], first)
        for attr in rest:
            obj = getattr(obj, attr)
    except AttributeError:
        return False
    return True


def test_the_table_of_layers_names_what_the_modules_have():
    body = _section(DOC.read_text(encoding="utf-8"), "## The layers")
    rows = [line for line in body.splitlines() if line.startswith("| ") and "`beamjax/" in line]
    assert len(rows) >= 10
    checked, missing = 0, []
    for row in rows:
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", row)[1:-1]]
        modules = _row_modules(cells[1])
        for cell in cells[2:]:
            for span in SPAN.findall(cell):
                m = IDENTIFIER.match(span)
                if m is None:
                    continue  # a shape, a value or a command line
                checked += 1
                if not _has(modules, m.group(1)):
                    missing.append(f"{cells[0]}: {m.group(1)}")
    assert checked > 100
    assert not missing, f"names in the table of docs/internals.md that its modules lack: {missing}"
