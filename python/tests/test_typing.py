"""The types a user sees. mypy --strict on the Python a user copies:
every ```python block of README.md and python/README.md, the examples in
python/examples/, and the package's own __init__.py and stubs
(voi/_voi.pyi), checked against the installed package; and mypy's
stubtest, which holds the stubs to the installed module (every name, its
kind and its signature, and nothing the module lacks). python/test.sh
installs mypy, pandas-stubs and matplotlib into the venv. Without mypy
the test fails under test.sh (VOI_TEST_SH=1) and skips, saying so,
elsewhere."""

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = {"readme": ROOT / "README.md", "python_readme": ROOT / "python" / "README.md"}


def _blocks(path: Path) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", path.read_text(), flags=re.S | re.M)


@pytest.mark.parametrize("doc", sorted(DOCS))
def test_the_docs_have_python_to_check(doc: str) -> None:
    # Otherwise the check below would pass on nothing.
    assert _blocks(DOCS[doc]), f"{DOCS[doc]}: no ```python block"


def test_the_docs_examples_and_stubs_pass_mypy_strict_and_stubtest(tmp_path: Path) -> None:
    if importlib.util.find_spec("mypy") is None:
        if os.environ.get("VOI_TEST_SH"):
            pytest.fail("mypy is not installed in the test venv (python/test.sh installs it)")
        pytest.skip("mypy is not installed (python/test.sh installs it): pip install mypy pandas pandas-stubs matplotlib")
    files = []
    for doc, path in sorted(DOCS.items()):
        for i, block in enumerate(_blocks(path), 1):
            f = tmp_path / f"{doc}_block_{i}.py"
            f.write_text(block)
            files.append(str(f))
    examples = sorted(str(p) for p in (ROOT / "python" / "examples").glob("*.py"))
    assert examples, "no example in python/examples"
    package = ROOT / "python" / "python" / "voi"
    strict = [sys.executable, "-m", "mypy", "--strict", "--no-color-output", *files, *examples,
              str(package / "__init__.py"), str(package / "_voi.pyi")]
    # The stubs against the module that is installed (stubtest imports it).
    stubtest = [sys.executable, "-m", "mypy.stubtest", "--concise", "voi"]
    # Both at once (stubtest cannot use a cache; it takes the longer). The
    # cache of mypy: MYPY_CACHE_DIR when set (test.sh keeps one in the
    # venv), else the temporary directory (cwd).
    runs = {name: subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            for name, cmd in (("mypy --strict", strict), ("stubtest", stubtest))}
    failed = []
    for name, run in runs.items():
        out, _ = run.communicate()
        if run.returncode != 0:
            failed.append(f"{name} failed:\n{out}")
    assert not failed, "\n".join(failed)
