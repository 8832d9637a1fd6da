"""The architecture rules (tools/check_architecture.py): no private names across modules, no
import cycles between the folders of railrig.  The checker is run on the repository, and on
small planted trees to show that it finds what it is meant to find."""

from __future__ import annotations

import importlib.util
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def checker():
    spec = importlib.util.spec_from_file_location("check_architecture",
                                                  ROOT / "tools" / "check_architecture.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text), encoding="utf-8")
    return tmp_path


def test_repository_follows_the_rules(checker):
    problems = checker.check(ROOT)
    assert problems == [], "\n".join(problems)


def test_private_names_are_found(checker, tmp_path):
    root = _tree(tmp_path, {
        "src/railrig/__init__.py": "",
        "src/railrig/alpha.py": "def _hidden():\n    return 1\n\ndef shown():\n    return 2\n",
        "src/railrig/beta.py": """
            from .alpha import shown


            def f():
                from .alpha import _hidden  # a lazy import counts as well
                return _hidden() + shown()
            """,
        "src/railrig/gamma/__init__.py": "",
        "src/railrig/gamma/_helpers.py": "X = 1\n",
        "src/railrig/gamma/inside.py": "from ._helpers import X\n",
        "src/railrig/delta.py": "from .gamma._helpers import X\n",
        "tests/test_x.py": """
            import railrig.alpha as al
            from railrig import alpha


            def test_it():
                assert al._hidden() == alpha._hidden() == 1
            """,
    })
    problems = checker.check(root)
    text = "\n".join(problems)
    assert "src/railrig/beta.py:6: imports the private name _hidden from railrig.alpha" in text
    assert ("src/railrig/delta.py:1: imports the private module railrig.gamma._helpers from "
            "outside railrig.gamma") in text
    assert "tests/test_x.py:7: uses the private name _hidden of railrig.alpha" in text
    # one line per place (both reads on line 7 name the same thing); gamma/inside.py may use
    # its own package's private module
    assert len(problems) == 3
    assert not any("inside.py" in p for p in problems)


def test_cycles_between_folders_are_found_with_their_chain(checker, tmp_path):
    root = _tree(tmp_path, {
        "src/railrig/__init__.py": "",
        "src/railrig/flat.py": "from .one import a\n",
        "src/railrig/one/__init__.py": "",
        "src/railrig/one/a.py": "from ..two.b import B\nA = 1\n",
        "src/railrig/two/__init__.py": "",
        "src/railrig/two/b.py": """
            B = 2


            def later():
                from ..three import c
                return c
            """,
        "src/railrig/three/__init__.py": "",
        "src/railrig/three/c.py": "from railrig.one import a\n",
        "src/railrig/four/__init__.py": "from .. import flat\n",
    })
    problems = checker.check(root)
    assert len(problems) == 1
    lines = problems[0].splitlines()
    assert lines[0] == "import cycle between folders: one -> two -> three -> one"
    assert "src/railrig/one/a.py:1: one imports railrig.two.b" in lines[1]
    assert "src/railrig/two/b.py:6: two imports railrig.three" in lines[2]
    assert "src/railrig/three/c.py:1: three imports railrig.one" in lines[3]


def test_no_cycle_no_problem_and_command_line(checker, tmp_path, capsys):
    root = _tree(tmp_path, {
        "src/railrig/__init__.py": "",
        "src/railrig/one/__init__.py": "from ..two import b\n",
        "src/railrig/two/__init__.py": "",
        "src/railrig/two/b.py": "from .. import flat\n",
        "src/railrig/flat.py": "from .one import b\n",  # flat modules are not units
    })
    assert checker.main(["--root", str(root)]) == 0
    assert "no import cycles" in capsys.readouterr().out
    (root / "src/railrig/two/b.py").write_text("from ..one import b\n", encoding="utf-8")
    assert checker.main(["--root", str(root)]) == 1
    assert "one -> two -> one" in capsys.readouterr().out


def test_module_cycles_inside_an_opted_in_folder_only(checker, tmp_path, capsys):
    # report/: a -> b (lazily) -> sub.c -> a is a cycle between its modules; other/ has one too
    # but is not opted in; an import of a name from another folder is no step of this rule
    root = _tree(tmp_path, {
        "src/railrig/__init__.py": "",
        "src/railrig/report/__init__.py": "from .a import A\n",
        "src/railrig/report/a.py": "from .b import B\nfrom ..other.x import X\nA = 1\n",
        "src/railrig/report/b.py": """
            B = 2


            def later():
                from .sub.c import C
                return C
            """,
        "src/railrig/report/sub/__init__.py": "",
        "src/railrig/report/sub/c.py": "from ..a import A\nC = 3\n",
        "src/railrig/other/__init__.py": "",
        "src/railrig/other/x.py": "from .y import Y\nX = 4\n",
        "src/railrig/other/y.py": "from .x import X\nY = 5\n",
    })
    problems = checker.check(root, ("report",))
    assert len(problems) == 1
    lines = problems[0].splitlines()
    assert lines[0] == ("import cycle between modules of report/: report.a -> report.b -> "
                        "report.sub.c -> report.a")
    assert "src/railrig/report/a.py:1: report.a imports report.b" in lines[1]
    assert "src/railrig/report/b.py:6: report.b imports report.sub.c" in lines[2]
    assert "src/railrig/report/sub/c.py:1: report.sub.c imports report.a" in lines[3]
    # not opted in: no problem; opted in on the command line: other/ is flagged as well
    assert checker.check(root, ()) == []
    assert checker.main(["--root", str(root), "--acyclic-folder", "other"]) == 1
    out = capsys.readouterr().out
    assert "modules of other/: other.x -> other.y -> other.x" in out
    assert "report/" not in out
    (root / "src/railrig/report/sub/c.py").write_text("C = 3\n", encoding="utf-8")
    assert checker.check(root, ("report",)) == []
