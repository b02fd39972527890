"""The stubs' docstrings against the runtime: every exception the runtime
raises for a documented kind of bad call is listed in the Raises section
of that function's docstring in voi/_voi.pyi (stubtest holds the
signatures; this holds the errors)."""

import ast
import math
from pathlib import Path

import pytest

import voi

STUB = Path(voi.__file__).with_name("_voi.pyi")
if not STUB.exists():  # an installed wheel without the source tree's stub
    STUB = Path(__file__).resolve().parents[1] / "python" / "voi" / "_voi.pyi"


def _raises_sections() -> dict[str, set[str]]:
    """Qualified name -> the exception names of its Raises section."""
    out: dict[str, set[str]] = {}
    tree = ast.parse(STUB.read_text())

    def visit(body: list[ast.stmt], prefix: str) -> None:
        for node in body:
            if isinstance(node, ast.ClassDef):
                visit(node.body, f"{node.name}.")
            elif isinstance(node, ast.FunctionDef):
                doc = ast.get_docstring(node) or ""
                if "Raises\n------" not in doc:
                    continue
                section = doc.split("Raises\n------", 1)[1]
                names = set()
                for line in section.splitlines()[1:]:
                    if line and not line.startswith(" "):
                        if line.endswith("-----") or line.endswith("----"):
                            break
                        names.add(line.strip())
                # A heading (Warns, Notes) ends the section.
                names = {n for n in names if n.endswith("Error") or n.endswith("Interrupt")}
                out[f"{prefix}{node.name}"] = names

    visit(tree.body, "")
    return out


PAPER = voi.System.preset("paper")

CASES = [
    ("System.from_toml", lambda: voi.System.from_toml("no/such/file.toml")),
    ("System.from_toml", lambda: voi.System.from_toml_str("[system]\nA = 1\n")),
    ("System.from_toml_str", lambda: voi.System.from_toml_str("[system]\nA = 1\n")),
    ("solve", lambda: voi.solve(PAPER, math.nan)),
    ("solve", lambda: voi.solve(PAPER, "0.3")),
    ("solve", lambda: voi.solve(PAPER, 0.3, grid=10_001, max_memory=2**63)),
    ("compare", lambda: voi.compare(PAPER, [])),
    ("compare", lambda: voi.compare(PAPER, "0.3")),
    ("best_period", lambda: voi.best_period(PAPER, -1.0)),
    ("best_period", lambda: voi.best_period(PAPER, "x")),
    ("certify", lambda: voi.certify(PAPER, 0.0)),
    ("certify", lambda: voi.certify(PAPER, "1")),
    ("simulate", lambda: voi.simulate(PAPER, "voip")),
    ("simulate", lambda: voi.simulate(PAPER, "voip", theta="1")),
    ("simulate", lambda: voi.simulate(PAPER, "always", trials=10**15)),
]


@pytest.mark.parametrize("name, call", CASES, ids=[f"{n}-{i}" for i, (n, _) in enumerate(CASES)])
def test_the_stub_lists_every_error_the_runtime_raises(name: str, call: object) -> None:
    sections = _raises_sections()
    assert name in sections, f"{name}: no Raises section in {STUB}"
    with pytest.raises(Exception) as e:
        call()  # type: ignore[operator]
    assert type(e.value).__name__ in sections[name], (name, type(e.value).__name__, sections[name])
