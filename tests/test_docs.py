"""The documentation names only what exists: every ``*.py`` path (and ``dir/*.md``,
``dir/*.toml``), every dotted ``ebvs_hybrid.x.y`` name and every cited section in README.md,
docs/*.md and the package's docstrings is a file of the repository, an importable module with
that attribute, a heading of that page; the README stays a short user's guide and says the
CLI's JSON keys; ``simulate`` names every registered strategy."""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

ROOT = Path(__file__).parents[1]
PKG = ROOT / "ebvs_hybrid"
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

# Files the documentation tells a reader to create (docs/extending.md's worked example).
TO_BE_WRITTEN = {"ebvs_hybrid/hybrid/strategies/creep.py"}

PATH = re.compile(r"(?<![\w./-])((?:[\w.-]+/)*[\w-]+\.py|(?:[\w.-]+/)+[\w.-]+\.(?:md|toml))\b")
DOTTED = re.compile(r"\bebvs_hybrid(?:\.\w+)+")


def docstrings(path: Path) -> str:
    """Every module, class and function docstring of one source file, joined."""
    tree = ast.parse(path.read_text())
    nodes = [tree] + [n for n in ast.walk(tree) if isinstance(n, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))]
    return "\n".join(d for d in (ast.get_docstring(n) for n in nodes) if d)


def texts() -> list[tuple[str, str]]:
    out = [(str(p.relative_to(ROOT)), p.read_text()) for p in DOCS]
    out += [(str(p.relative_to(ROOT)), docstrings(p)) for p in sorted(PKG.rglob("*.py"))]
    return out


def path_exists(name: str) -> bool:
    """A path as the docs write it: from the repository's root, or inside the package
    (``hybrid/regions.py`` for ``ebvs_hybrid/hybrid/regions.py``)."""
    return name in TO_BE_WRITTEN or (ROOT / name).is_file() or (PKG / name).is_file()


def resolves(dotted: str) -> bool:
    """``ebvs_hybrid.a.b.c``: the longest importable module prefix, then attributes."""
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        if "/".join(parts[:k]) + ".py" in TO_BE_WRITTEN:
            return True
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ImportError:
            continue
        for attr in parts[k:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


def test_the_path_and_name_extractors_find_what_they_should():
    text = "see `ebvs_hybrid/hybrid/regions.py`, hybrid/jumps.py, :mod:`~ebvs_hybrid.hybrid.jumps`, docs/x.md, my.toml, r.csv"
    assert PATH.findall(text) == ["ebvs_hybrid/hybrid/regions.py", "hybrid/jumps.py", "docs/x.md"]
    assert DOTTED.findall(text) == ["ebvs_hybrid.hybrid.jumps"]
    assert not path_exists("ebvs_hybrid/strategies/creep.py") and not resolves("ebvs_hybrid.hybrid.regions.is_event")
    assert path_exists("hybrid/regions.py") and resolves("ebvs_hybrid.hybrid.strategies.REGISTRY")


def test_every_path_the_docs_name_exists():
    missing = sorted({(where, p) for where, text in texts() for p in PATH.findall(text) if not path_exists(p)})
    assert not missing, missing


def test_every_dotted_name_the_docs_name_resolves():
    missing = sorted({(where, d) for where, text in texts() for d in DOTTED.findall(text) if not resolves(d)})
    assert not missing, missing


def test_the_readme_is_a_short_guide_that_points_to_docs():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 350
    for page in ("docs/design.md", "docs/engines.md", "docs/model.md", "docs/reliability.md", "docs/results.md"):
        assert page in readme and (ROOT / page).is_file(), page


def test_the_readme_states_the_two_set_up_commands_and_the_exact_json_keys(capsys):
    """The keys the README says ``ebvs simulate --json`` prints are the keys it prints."""
    import json

    from ebvs_hybrid.cli.main import main

    readme = (ROOT / "README.md").read_text()
    assert "make demo" in readme and "make test" in readme
    assert main(["simulate", "paper-5.2", "--engine", "sampled", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    block = readme.split("prints one object with exactly these keys:")[1].split("(`--diagnostics`")[0]
    events, modes = block.split("(a list of")[1].split(")")[0], block.split("(seconds in each mode:")[1].split(")")[0]
    named = set(re.findall(r"[\w.]+", re.sub(r"\(a list of[^)]*\)|\(seconds in each mode:[^)]*\)", "", block)))
    assert set(out) <= named and named - set(out) <= {"and"}, set(out) ^ named
    assert set(re.findall(r"\w+", events)) == set(out["events"][0]), events
    assert set(re.findall(r"\w+", modes)) == set(out["time_in_mode"]), modes


def test_simulate_names_every_registered_strategy():
    import ebvs_hybrid
    from ebvs_hybrid.hybrid.strategies import REGISTRY

    text = ebvs_hybrid.simulate.__doc__
    assert all(f"``{name}``" in text for name in REGISTRY), [n for n in REGISTRY if f"``{n}``" not in text]


SECTION = re.compile(r"\b(docs/\w+\.md),? \(?[*\"“]([^*\"”]+)[*\"”]")


def sections(page: Path) -> set[str]:
    """A page's headings and bold run-in heads, without backticks or a closing full stop."""
    text = page.read_text()
    heads = re.findall(r"^#+ (.+)$", text, flags=re.M) + re.findall(r"\*\*([^*]+)\*\*", text)
    return {" ".join(h.replace("`", "").split()).rstrip(".") for h in heads}


def test_every_section_the_docs_cite_exists():
    cited = {(where, page, name) for where, text in texts() for page, name in SECTION.findall(text)}
    cited |= {("tests/test_architecture.py", "docs/design.md", "The house")}
    missing = sorted(c for c in cited if " ".join(c[2].replace("`", "").split()) not in sections(ROOT / c[1]))
    assert len(cited) > 10 and not missing, missing
