"""The wheel that python/test.sh builds: one stable-ABI wheel (cp39-abi3)
that installs into a fresh venv and runs there without a Rust toolchain.

The wheel comes from VOI_WHEEL (python/test.sh exports it, with
VOI_TEST_SH=1). Under test.sh a missing or absent wheel fails the tests;
run outside test.sh (plain `pytest`, VOI_TEST_SH unset) without VOI_WHEEL
they skip, saying so, since there is no wheel to check. VOI_WHEEL_PYTHON
may name another CPython (≥ 3.9) for the fresh venv, e.g. the oldest one
the wheel claims (default: the interpreter running the tests).
"""

import json
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import voi


@pytest.fixture(scope="module")
def wheel() -> Path:
    path = os.environ.get("VOI_WHEEL")
    if not path:
        if os.environ.get("VOI_TEST_SH"):
            pytest.fail("VOI_WHEEL is not set, yet python/test.sh runs the tests (it exports the wheel it built)")
        pytest.skip("VOI_WHEEL is not set: python/test.sh builds the wheel and sets it (or set VOI_WHEEL=path/to/voi-*.whl)")
    wheel = Path(path)
    if not wheel.is_file():
        pytest.fail(f"VOI_WHEEL={path}: no such file")
    return wheel


def test_the_wheel_is_one_stable_abi_wheel_for_cpython_3_9_and_later(wheel: Path) -> None:
    # name-version-python-abi-platform.whl
    name, _version, python, abi, platform = wheel.name[: -len(".whl")].split("-")
    assert (name, python, abi) == ("voi", "cp39", "abi3"), wheel.name
    assert "cp39-abi3" in wheel.name
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        meta = next(n for n in names if n.endswith(".dist-info/WHEEL"))
        tags = [line.split(":", 1)[1].strip() for line in z.read(meta).decode().splitlines() if line.startswith("Tag:")]
        # A compressed tag set (manylinux2014_x86_64.manylinux_2_17_x86_64)
        # is one Tag line per platform.
        assert sorted(tags) == sorted(f"cp39-abi3-{p}" for p in platform.split(".")), tags
        # The extension is built for the limited API (its suffix says so),
        # and the typing files ship with it.
        assert "voi/_voi.abi3.so" in names or "voi/_voi.pyd" in names, names
        assert {"voi/__init__.py", "voi/_voi.pyi", "voi/py.typed"} <= set(names), names
        # The examples' extra brings what mypy --strict needs for them.
        metadata = z.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
        for dep in ("matplotlib", "pandas", "pandas-stubs"):
            assert re.search(rf"^Requires-Dist: {dep}\b.*extra == .examples.", metadata, re.M), dep


def _glibc_of_tag(platform: str) -> tuple[int, int]:
    """The glibc a wheel's platform tag promises to run on: the least of
    its tags (manylinux_2_17_x86_64, manylinux2014_x86_64 = 2.17, …)."""
    legacy = {"manylinux1": (2, 5), "manylinux2010": (2, 12), "manylinux2014": (2, 17)}
    found = []
    for tag in platform.split("."):
        m = re.match(r"manylinux_(\d+)_(\d+)_", tag)
        if m:
            found.append((int(m.group(1)), int(m.group(2))))
        for name, v in legacy.items():
            if tag.startswith(name + "_"):
                found.append(v)
    assert found, f"no manylinux tag in {platform}"
    return min(found)


def test_the_wheels_tag_is_the_glibc_its_library_needs(wheel: Path) -> None:
    """The extension's versioned glibc symbols (GLIBC_x.y in its dynamic
    string table) need no newer glibc than its platform tag claims: the
    wheel runs where pip installs it."""
    platform = wheel.name[: -len(".whl")].split("-")[4]
    if not platform.startswith(("manylinux", "linux")):
        pytest.skip(f"not a Linux wheel: {platform}")
    with zipfile.ZipFile(wheel) as z:
        lib = z.read("voi/_voi.abi3.so")
    needed = max(
        (int(a), int(b)) for a, b in re.findall(rb"GLIBC_(\d+)\.(\d+)(?:\.\d+)?\x00", lib)
    )
    assert needed <= _glibc_of_tag(platform), (platform, needed)


def _path_without_rust() -> str:
    """PATH less every directory that holds cargo or rustc."""
    keep = []
    for d in os.environ.get("PATH", "").split(os.pathsep):
        if d and not any(os.path.exists(os.path.join(d, tool)) for tool in ("cargo", "rustc")):
            keep.append(d)
    return os.pathsep.join(keep)


CHILD = """
import json, shutil, sys
import voi
assert shutil.which("cargo") is None, shutil.which("cargo")
assert shutil.which("rustc") is None, shutil.which("rustc")
sol = voi.solve(voi.System.preset("paper"), theta=0.3, grid=33)
print(json.dumps({
    "python": list(sys.version_info[:2]),
    "prefix": sys.prefix,
    "module": voi._voi.__file__,
    "optimal_cost": sol.optimal_cost,
    "optimal_rate": sol.optimal_rate,
    "shape": list(sol.V.shape),
}))
"""


def test_the_wheel_installs_and_solves_in_a_fresh_venv_without_rust(wheel: Path, tmp_path: Path) -> None:
    python = os.environ.get("VOI_WHEEL_PYTHON", sys.executable)
    env_dir = tmp_path / "venv"
    # A venv without pip of its own (ensurepip would take seconds): this
    # venv's pip installs into it.
    subprocess.run([python, "-m", "venv", "--without-pip", str(env_dir)], check=True)
    bin_dir = env_dir / ("Scripts" if os.name == "nt" else "bin")
    child_python = bin_dir / ("python.exe" if os.name == "nt" else "python")
    # The wheel and its dependencies (numpy, from the registry or pip's
    # cache): its metadata must bring what it needs.
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--python", str(child_python)]
    subprocess.run([*pip, "install", "--quiet", str(wheel)], check=True)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV", "CARGO", "RUSTUP"))}
    env["PATH"] = os.pathsep.join([str(bin_dir), _path_without_rust()])
    out = subprocess.run(
        [str(child_python), "-c", CHILD], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)

    # It ran the wheel's module in the fresh venv, on a CPython >= 3.9.
    assert tuple(got["python"]) >= (3, 9)
    assert Path(got["prefix"]).resolve() == env_dir.resolve()
    assert Path(got["module"]).resolve().is_relative_to(env_dir.resolve()), got["module"]

    # Its answer obeys the bounds of the closed-form policies: the optimum
    # costs no more than sending always or never, computed here (the
    # parent venv) by voi.compare on the same grid.
    paper = voi.System.preset("paper")
    costs = {r["policy"]: r["total_cost"] for r in voi.compare(paper, 0.3, policies=["always", "never"], grid=33)}
    assert 0.0 < got["optimal_cost"] <= min(costs["always"], costs["never"]), (got, costs)
    assert 0.0 < got["optimal_rate"] < 1.0, got
    # And it is the parent's answer: the same wheel, the same library call.
    ref = voi.solve(paper, theta=0.3, grid=33)
    assert got["optimal_cost"] == ref.optimal_cost
    assert got["shape"] == list(ref.V.shape) == [paper.stages] + [33] * ref.grid_dim, got

