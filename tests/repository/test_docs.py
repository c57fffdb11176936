"""The documentation inside the repository: every reference resolves, nothing points outside.

* every equation label (F#), paper equation [P#] and "formulation.md §N" cited in ``beamjax/`` is
  defined in ``docs/formulation.md``;
* no file of ``beamjax/``, ``docs/``, ``examples/`` or the README refers to notes that are not in
  the repository (the working notes' names, ``shared/``, issue numbers);
* the README's quick start is the two-line block that ``.ci/run`` runs;
* every relative link of the README and of ``docs/*.md`` resolves to a file of the repository.
"""

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FORMULATION = ROOT / "docs" / "formulation.md"
README = ROOT / "README.md"

F_LABEL = re.compile(r"\(F[0-9]+[a-z]?\)")
P_LABEL = re.compile(r"\[P[0-9]+\]")
# "formulation.md §4", "§4-§5", "§4–6", "§3.2", "§4, §7"
SECTION_REF = re.compile(r"formulation\.md,? ((?:§ ?[0-9]+(?:\.[0-9]+)?"
                         r"(?:\s*[-–]\s*§?[0-9]+(?:\.[0-9]+)?)?(?:,\s*)?)+)")
SECTION_NUMBER = re.compile(r"§ ?([0-9]+(?:\.[0-9]+)?)(?:\s*[-–]\s*§?([0-9]+(?:\.[0-9]+)?))?")

FORBIDDEN = [
    (re.compile(r"FORMULATION"), "the working notes' FORMULATION"),
    (re.compile(r"SCENES\.md"), "SCENES.md"),
    (re.compile(r"shared/"), "shared/"),
    (re.compile(r"issue [0-9]", re.IGNORECASE), "an issue number"),
]
TEXT_SUFFIXES = {".py", ".md", ".toml", ".txt", ".json", ".cfg", ".ini", ".rst", ".yaml", ".yml", ""}


def _code_text():
    return {p: p.read_text(encoding="utf-8") for p in sorted((ROOT / "beamjax").rglob("*.py"))}


def _doc_files():
    files = [README]
    for folder in ("beamjax", "docs", "examples"):
        files += [p for p in sorted((ROOT / folder).rglob("*"))
                  if p.is_file() and p.suffix in TEXT_SUFFIXES and "__pycache__" not in p.parts]
    return files


def _cited_sections(text):
    out = set()
    for m in SECTION_REF.finditer(text):
        for a, b in SECTION_NUMBER.findall(m.group(1)):
            out.add(a)
            if b:  # a range: every top-level section from a to b
                lo, hi = int(float(a)), int(float(b))
                out.update(str(n) for n in range(lo, hi + 1))
    return out


def test_every_label_and_section_cited_in_the_code_is_in_the_formulation():
    doc = FORMULATION.read_text(encoding="utf-8")
    lines = doc.splitlines()
    headings = [line for line in lines if line.startswith("#")]
    cited_f, cited_p, cited_s = {}, {}, {}
    for path, text in _code_text().items():
        rel = str(path.relative_to(ROOT))
        for label in F_LABEL.findall(text):
            cited_f.setdefault(label, rel)
        for label in P_LABEL.findall(text):
            cited_p.setdefault(label, rel)
        for number in _cited_sections(text):
            cited_s.setdefault(number, rel)
    assert cited_f and cited_p and cited_s  # the patterns find the code's citations

    # each (F#) is an anchor: a heading, or a paragraph (or list item) that starts with the bold label
    anchors = {label for label in cited_f
               if any(re.match(r"\s*(?:[*-]\s+)?" + re.escape(f"**{label}**"), line) for line in lines)
               or any(label in h for h in headings)}
    missing = {label: where for label, where in cited_f.items() if label not in anchors}
    assert not missing, f"(F#) labels cited in beamjax/ without an anchor in docs/formulation.md: {missing}"

    # each [P#] has a row in the table of the paper's equations
    rows = {line.split("|")[1].strip() for line in lines if line.startswith("| [P")}
    missing = {label: where for label, where in cited_p.items() if label not in rows}
    assert not missing, ("[P#] labels cited in beamjax/ missing from the table of docs/formulation.md: "
                         f"{missing}")

    # each §N is a numbered section (## §N) and each §N.M a subsection (### §N.M)
    numbers = set()
    for h in headings:
        m = re.match(r"#+ §([0-9]+(?:\.[0-9]+)?) ", h)
        if m:
            numbers.add(m.group(1))
    assert {str(n) for n in range(9)} <= numbers  # §0 … §8
    missing = {n: where for n, where in cited_s.items() if n not in numbers}
    assert not missing, f"sections cited in beamjax/ missing from docs/formulation.md: {missing}"


def _repository_files():
    """Every text file of the repository that is ours (this file names the forbidden patterns)."""
    files = _doc_files()
    for folder in ("benchmarks", "notebooks", "tests", ".ci"):
        files += [p for p in sorted((ROOT / folder).rglob("*"))
                  if p.is_file() and p.suffix in TEXT_SUFFIXES | {".ipynb"} and "__pycache__" not in p.parts
                  and p != Path(__file__).resolve()]
    return files + [ROOT / "pyproject.toml"]


def test_no_reference_points_outside_the_repository():
    found = []
    for path in _repository_files():
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        for number, line in enumerate(text.splitlines(), 1):
            for pattern, what in FORBIDDEN:
                if pattern.search(line):
                    found.append(f"{path.relative_to(ROOT)}:{number}: {what}: {line.strip()[:100]}")
    assert not found, "references to material outside the repository:\n" + "\n".join(found)


def _quick_start_block(text):
    lines = text.splitlines()
    start = lines.index("## Quick start")
    fences = [i for i in range(start, len(lines)) if lines[i].startswith("```")]
    return lines[fences[0] + 1:fences[1]]


def _ci_command_python(text):
    """The extraction of ``.ci/run`` (awk over README.md, then ``sed -n 2p``) in Python."""
    out, q, n = [], False, 0
    for line in text.splitlines():
        if line.startswith("## Quick start"):
            q = True
        if q and line.startswith("```"):
            n += 1
            continue
        if q and n == 1:
            out.append(line)
    return out[1] if len(out) > 1 else ""


def test_readme_quick_start_is_the_command_that_ci_runs():
    text = README.read_text(encoding="utf-8")
    block = [line for line in _quick_start_block(text) if line.strip()]
    assert len(block) == 2, block
    assert len(_quick_start_block(text)) == 2  # no blank lines either: .ci/run takes line 2

    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    m = re.search(r"awk '([^']*)' README\.md \| sed -n 2p", ci)
    assert m, "the extraction of .ci/run changed; update this test"
    assert _ci_command_python(text) == block[1]
    if shutil.which("awk") is None:
        pytest.skip("awk is not installed")
    awk = subprocess.run(["awk", m.group(1), str(README)], capture_output=True, text=True, check=True)
    assert awk.stdout.splitlines()[1] == block[1]


LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)|!\[[^\]]*\]\(([^)\s]+)\)")


def test_relative_links_resolve():
    broken = []
    for md in [README] + sorted((ROOT / "docs").glob("*.md")):
        for m in LINK.finditer(md.read_text(encoding="utf-8")):
            target = m.group(1) or m.group(2)
            if re.match(r"[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
                continue  # external (http:, mailto:) or an anchor in the same file
            path = (md.parent / target.split("#")[0]).resolve()
            if not path.exists() or ROOT not in path.parents and path != ROOT:
                broken.append(f"{md.relative_to(ROOT)}: {target}")
    assert not broken, "links that do not resolve to a file of the repository:\n" + "\n".join(broken)
