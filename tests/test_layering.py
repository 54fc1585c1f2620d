"""The layering of docs/architecture.md is true: every import in src/ (lazy ones and those under
TYPE_CHECKING included) is an edge the document allows, the config system stays in its rooms, and no two
modules import each other, directly or around a cycle; and the concepts with one owner keep it (nothing but
``InputPipeline`` reads or writes the keys of the input pipeline's schema, nothing but ``RunDir`` spells the
run directory's file names)."""

from __future__ import annotations

import ast
import re
from collections import defaultdict
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src"
DOC = REPO / "docs" / "architecture.md"
PACKAGE = "minklocpp"
ENTRY = "(entry)"  # src/*.py and src/hydra_plugins/


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _names(cell: str) -> set[str]:
    """`a`, `b.c`, entry scripts -> {"a", "b.c", "(entry)"}; "—" -> set()."""
    out = set(re.findall(r"`([^`]+)`", cell))
    if "entry scripts" in cell:
        out.add(ENTRY)
    return out


def read_rules(doc: Path) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """(room -> the rooms and modules it may import, library -> the rooms that may import it), from the two
    tables of the document (their header rows: ``| room | may import |`` and ``| library | only in |``)."""
    rooms: dict[str, set[str]] = {}
    libraries: dict[str, set[str]] = {}
    table = None
    for line in doc.read_text().splitlines():
        if not line.startswith("|"):
            table = None
            continue
        cells = _cells(line)
        if cells[:2] == ["room", "may import"]:
            table = rooms
        elif cells[:2] == ["library", "only in"]:
            table = libraries
        elif table is not None and not set(cells[0]) <= set("-: "):
            (key,) = _names(cells[0])
            table[key] = _names(cells[1])
    if not rooms or not libraries:
        raise AssertionError(f"{doc}: the tables '| room | may import |' and '| library | only in |' were not found")
    return rooms, libraries


def _module_name(path: Path, src: Path) -> str:
    parts = list(path.relative_to(src).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_module(name: str, src: Path) -> bool:
    base = src.joinpath(*name.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def imports(path: Path, src: Path) -> list[tuple[int, str]]:
    """(line, imported module) of every import in the file: relative imports resolved, ``from a import b``
    counted as ``a.b`` where that is a module of the tree."""
    name = _module_name(path, src)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            subs = [f"{target}.{a.name}" for a in node.names if _is_module(f"{target}.{a.name}", src)]
            out += [(node.lineno, t) for t in subs] or [(node.lineno, target)]
    return out


def room_of(module: str) -> str:
    """``minklocpp.data.layout`` -> ``data``; ``minklocpp.io`` -> ``io``; a script or plugin -> the entry room."""
    parts = module.split(".")
    return parts[1] if parts[0] == PACKAGE and len(parts) > 1 else (PACKAGE if parts == [PACKAGE] else ENTRY)


def _allowed(target: str, allowed: set[str]) -> bool:
    rest = target.split(".", 1)[1] if "." in target else ""
    return any(rest == a or rest.startswith(a + ".") for a in allowed)


def violations(src: Path, doc: Path) -> list[str]:
    """Every import in ``src`` that ``doc`` does not allow, and every import cycle between modules."""
    rooms, libraries = read_rules(doc)
    problems: list[str] = []
    graph: dict[str, set[str]] = defaultdict(set)
    for path in sorted(src.rglob("*.py")):
        if any(part.endswith(".egg-info") or part == "__pycache__" for part in path.parts):
            continue
        module = _module_name(path, src)
        room = room_of(module)
        where = f"{path.relative_to(src.parent)}"
        if room not in rooms and room not in (ENTRY, PACKAGE):
            problems.append(f"{where}: room '{room}' is not in the table of {doc.name}")
            continue
        for line, target in imports(path, src):
            top = target.split(".")[0]
            if top in libraries and room not in libraries[top]:
                problems.append(f"{where}:{line}: imports {target}; {top} is only for {sorted(libraries[top])}")
            if top != PACKAGE:
                continue
            graph[module].add(target)
            other = room_of(target)
            if room in (ENTRY, PACKAGE) or other == room:
                continue
            if not _allowed(target, rooms.get(room, set())):
                problems.append(
                    f"{where}:{line}: {room} imports {target}, which {doc.name} does not allow "
                    f"({room} may import {sorted(rooms[room]) or 'nothing of the package'})"
                )
    problems += [f"import cycle: {' -> '.join(c + [c[0]])}" for c in cycles(graph)]
    return problems


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle (a list of modules) per strongly connected component with more than one module or a self-loop."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in graph.get(v, ()):
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_every_import_in_src_is_allowed_by_the_architecture_document():
    problems = violations(SRC, DOC)
    assert not problems, "\n".join(problems)


def _tree(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return root


CLEAN = {
    "minklocpp/__init__.py": "",
    "minklocpp/io.py": "import json\n",
    "minklocpp/data/__init__.py": "",
    "minklocpp/data/batch.py": "from minklocpp.io import json\n",
    "minklocpp/data/layout.py": "from . import batch\n",
    "minklocpp/models/__init__.py": "",
    "minklocpp/models/net.py": "from minklocpp.data.batch import Batch\n",
    "minklocpp/tasks/__init__.py": "",
    "minklocpp/tasks/run.py": "import hydra\nfrom minklocpp.models import net\n",
    "train.py": "import hydra\nfrom minklocpp.tasks.run import main\n",
}


@pytest.mark.parametrize(
    "planted, message",
    [
        (
            {"minklocpp/data/layout.py": "def f():\n    from minklocpp.models.net import Net\n"},
            r"minklocpp/data/layout.py:2: data imports minklocpp.models.net, which architecture.md does not allow",
        ),
        ({"minklocpp/models/net.py": "from minklocpp.data import layout\n"}, r"models imports minklocpp.data.layout"),
        (
            {
                "minklocpp/data/batch.py": (
                    "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from omegaconf import DictConfig\n"
                )
            },
            r"minklocpp/data/batch.py:3: imports omegaconf; omegaconf is only for",
        ),
        ({"minklocpp/models/net.py": "import hydra.utils\n"}, r"imports hydra.utils; hydra is only for"),
        (
            {"minklocpp/data/batch.py": "from .layout import X\n"},
            r"import cycle: minklocpp.data.batch -> minklocpp.data.layout -> minklocpp.data.batch",
        ),
        ({"minklocpp/gadgets/__init__.py": ""}, r"room 'gadgets' is not in the table"),
    ],
)
def test_a_planted_violation_is_found(tmp_path, planted, message):
    src = _tree(tmp_path / "src", CLEAN)
    assert violations(src, DOC) == []  # the clean tree passes
    _tree(src, planted)
    problems = violations(src, DOC)
    assert any(re.search(message, p) for p in problems), problems


# ---------------------------------------------------------------------------------------------- owners

PIPELINE_MODULE = Path("minklocpp") / "data" / "input_pipeline.py"
# fields of the pipeline's schema that other records also name (the probe record, an index's cloud statistics,
# the export check, the modality config): the check cannot tell them apart, so it looks for the others
SHARED_WORDS = {"seed", "num_points", "max_points", "use_cloud", "use_image"}


def pipeline_keys(src: Path) -> set[str]:
    """The schema keys only the input pipeline has: the fields of the ``InputPipeline`` dataclass (read from its
    module with ``ast``) but :data:`SHARED_WORDS`."""
    tree = ast.parse((src / PIPELINE_MODULE).read_text())
    (cls,) = [n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "InputPipeline"]
    return {
        n.target.id for n in cls.body if isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name)
    } - SHARED_WORDS


def _key_uses(tree: ast.AST, keys: set[str]) -> list[tuple[int, str]]:
    """(line, key) of every string constant in ``keys`` used as a dict key: in a dict display, a subscript, an
    ``in`` test or the key argument of ``get`` / ``pop`` / ``setdefault``."""

    def key(node: ast.AST | None) -> str | None:
        return node.value if isinstance(node, ast.Constant) and node.value in keys else None

    out = []
    for node in ast.walk(tree):
        found: list[str | None] = []
        if isinstance(node, ast.Dict):
            found = [key(k) for k in node.keys]
        elif isinstance(node, ast.Subscript):
            found = [key(node.slice)]
        elif isinstance(node, ast.Compare) and any(isinstance(op, (ast.In, ast.NotIn)) for op in node.ops):
            found = [key(node.left)]
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.args
            and node.func.attr in ("get", "pop", "setdefault")
        ):
            found = [key(node.args[0])]
        out += [(node.lineno, k) for k in found if k is not None]
    return out


def pipeline_violations(src: Path) -> list[str]:
    """Every use of a key of the input pipeline's schema outside its module."""
    keys = pipeline_keys(src)
    problems = []
    for path in sorted(src.rglob("*.py")):
        if path.relative_to(src) == PIPELINE_MODULE or "__pycache__" in path.parts:
            continue
        for line, k in _key_uses(ast.parse(path.read_text(), str(path)), keys):
            problems.append(
                f"{path.relative_to(src.parent)}:{line}: uses the input pipeline's key '{k}'; only "
                f"InputPipeline ({PIPELINE_MODULE.as_posix()}) reads or writes its schema"
            )
    return problems


def test_nothing_but_input_pipeline_reads_or_writes_the_pipeline_schema():
    assert pipeline_keys(SRC) >= {"quantization_step", "quantizer", "image_size", "image_mean", "image_std"}
    problems = pipeline_violations(SRC)
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize(
    "planted, line",
    [
        ('meta = {"pipeline": {"quantization_step": 0.01, "max_points": None}}\n', 1),
        ("def f(p):\n    return p['image_size']\n", 2),
        ("def f(p):\n    return p.get('quantizer')\n", 2),
        ("def f(p):\n    return 'image_mean' in p\n", 2),
    ],
)
def test_a_planted_pipeline_dict_is_found(tmp_path, planted, line):
    src = _tree(tmp_path / "src", {**CLEAN, PIPELINE_MODULE.as_posix(): (SRC / PIPELINE_MODULE).read_text()})
    assert pipeline_violations(src) == []
    _tree(src, {"minklocpp/localization/reader.py": planted})
    (problem,) = pipeline_violations(src)
    assert problem.startswith(f"src/minklocpp/localization/reader.py:{line}: uses the input pipeline's key"), problem


RUN_DIR_MODULE = Path("minklocpp") / "run_dir.py"
# the modules that may spell a file name of the run directory, the names, and why each may
RUN_FILE_EXCEPTIONS: dict[str, tuple[set[str], str]] = {
    "minklocpp/io.py": (
        {
            "minklocpp_artefact.json",
            "checkpoints",
            "results.json",
            "finished.json",
            "descriptors.npz",
            ".run.lock",
            ".hydra",
            "config.yaml",
        },
        "defines ARTEFACT_MARKER (the marker of every folder the suite writes; RunDir.MARKER is it) and recognises an "
        "unmarked run directory by its files in a refusal; io lies below run_dir, which writes through it",
    ),
    "minklocpp/sparse/auto_backend.py": (
        {"sparse_backend.json"},
        "its per-machine cache ~/.cache/minklocpp/sparse_backend.json shares the name",
    ),
    "minklocpp/tasks/run_plan.py": (
        {
            "results.json",
            "finished.json",
            "diagnostics.json",
            "descriptors.npz",
            "checkpoints",
            "last.ckpt",
            "resume_overrides.yaml",
        },
        "the plan runner's, edited only with the plans it runs (a frozen copy of it is running them)",
    ),
}


def run_file_words(src: Path) -> set[str]:
    """Every part of a path of ``RunDir.FILES`` (``checkpoints/last.ckpt`` -> checkpoints, last.ckpt), read from
    its module with ``ast``: the string constants of the class's upper-case attributes, ``io.ARTEFACT_MARKER``."""

    def constants(tree: ast.AST) -> dict[str, str]:
        return {
            n.targets[0].id: n.value.value
            for n in ast.walk(tree)
            if isinstance(n, ast.Assign)
            and isinstance(n.targets[0], ast.Name)
            and isinstance(n.value, ast.Constant)
            and isinstance(n.value.value, str)
        }

    tree = ast.parse((src / RUN_DIR_MODULE).read_text())
    (cls,) = [n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "RunDir"]
    paths = {v for k, v in constants(cls).items() if k.isupper()}
    marker = constants(ast.parse((src / "minklocpp" / "io.py").read_text())).get("ARTEFACT_MARKER")
    return {part for p in paths | {marker} if p for part in p.split("/")}


def _docstrings(tree: ast.AST) -> set[int]:
    kinds = (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)
    return {
        id(n.body[0].value)
        for n in ast.walk(tree)
        if isinstance(n, kinds)
        and n.body
        and isinstance(n.body[0], ast.Expr)
        and isinstance(n.body[0].value, ast.Constant)
    }


def run_file_uses(path: Path, words: set[str]) -> list[tuple[int, str, set[str]]]:
    """(line, constant, the run files it names) of every string constant that is a path naming a run file
    (``"results.json"``, ``"**/checkpoints/last.ckpt"``, the ``/history.json`` of an f-string); docstrings and prose
    (text with spaces) are not paths."""
    tree = ast.parse(path.read_text(), str(path))
    docs = _docstrings(tree)
    out = []
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Constant)
            and isinstance(node.value, str)
            and id(node) not in docs
            and not any(c.isspace() for c in node.value)
        ):
            named = set(node.value.split("/")) & words
            if named:
                out.append((node.lineno, node.value, named))
    return out


def run_file_violations(src: Path, exceptions: dict[str, tuple[set[str], str]]) -> list[str]:
    """Every run file's name spelled outside ``RunDir`` and the exceptions, and every exception no longer needed."""
    words = run_file_words(src)
    problems, used = [], defaultdict(set)
    for path in sorted(src.rglob("*.py")):
        rel = path.relative_to(src)
        if rel == RUN_DIR_MODULE or "__pycache__" in path.parts:
            continue
        allowed = exceptions.get(rel.as_posix(), (set(), ""))[0]
        for line, value, named in run_file_uses(path, words):
            used[rel.as_posix()] |= named & allowed
            if named - allowed:
                problems.append(
                    f"{path.relative_to(src.parent)}:{line}: '{value}' spells a run file's name; only "
                    f"RunDir ({RUN_DIR_MODULE.as_posix()}) names the run directory's files: use its "
                    "attributes"
                )
    for module, (names, _) in exceptions.items():
        if (src / module).is_file() and names - used[module]:
            problems.append(f"src/{module}: the exception for {sorted(names - used[module])} is no longer needed")
    return problems


def test_nothing_but_run_dir_spells_the_run_directorys_file_names():
    assert run_file_words(SRC) >= {
        "results.json",
        "finished.json",
        "selection.json",
        "history.json",
        ".run.lock",
        "resume_overrides.yaml",
        "diagnostics.json",
        "descriptors.npz",
        "minklocpp_artefact.json",
        "sparse_backend.json",
    }
    problems = run_file_violations(SRC, RUN_FILE_EXCEPTIONS)
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize(
    "planted, found",
    [
        ('def f(run):\n    return run / "results.json"\n', "2: 'results.json' spells"),
        ('def f(run):\n    return f"{run}/history.json"\n', "2: '/history.json' spells"),
        ('GLOB = "**/checkpoints/last.ckpt"\n', "1: '**/checkpoints/last.ckpt' spells"),
        ('def f(run):\n    """Reads results.json."""\n    raise OSError(f"{run}: no results.json")\n', None),
    ],
)
def test_a_planted_run_file_name_is_found(tmp_path, planted, found):
    src = _tree(
        tmp_path / "src",
        {
            **CLEAN,
            RUN_DIR_MODULE.as_posix(): (SRC / RUN_DIR_MODULE).read_text(),
            "minklocpp/io.py": (SRC / "minklocpp" / "io.py").read_text(),
        },
    )
    exceptions = {"minklocpp/io.py": RUN_FILE_EXCEPTIONS["minklocpp/io.py"]}
    assert run_file_violations(src, exceptions) == []
    _tree(src, {"minklocpp/reporting/reader.py": planted})
    problems = run_file_violations(src, exceptions)
    if found is None:
        assert problems == []
    else:
        assert len(problems) == 1 and problems[0].startswith(f"src/minklocpp/reporting/reader.py:{found}"), problems
