"""A plain install works: the wheel, installed in a fresh virtual environment (no editable
finder, no checkout on the path), imports every module of the source tree, finds the model
files and runs the ``ebvs`` console script from another folder.

The environment is made without pip (``venv --without-pip``); the wheel goes in with this
interpreter's pip (``pip --python``), without its dependencies: those come from this
environment's site-packages, named in a ``.pth`` file. A path named in a ``.pth`` file is put
on ``sys.path`` without its own ``.pth`` files being run, so the ``__editable__`` finder that
``pip install -e`` leaves there never starts (the test checks that too).
"""

import json
import pkgutil
import subprocess
import sys
import sysconfig
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = """
import importlib, json, pkgutil, sys
import ebvs_hybrid
def fail(name):
    raise ImportError(name)
names = sorted(m.name for m in pkgutil.walk_packages(ebvs_hybrid.__path__, "ebvs_hybrid.", onerror=fail))
for name in names:
    importlib.import_module(name)
from ebvs_hybrid.scenario.definition import load_scenario, scenario_names
print(json.dumps({
    "file": ebvs_hybrid.__file__,
    "modules": ["ebvs_hybrid", *names],
    "meta_path": [repr(f) for f in sys.meta_path],
    "scenarios": scenario_names(),
    "robot": load_scenario("paper-5.2").robot.name,
}))
"""


def source_modules() -> list[str]:
    """Every module of the checkout: ``ebvs_hybrid/`` and ``models/`` (shipped as ``ebvs_hybrid.models``)."""
    found = ["ebvs_hybrid", "ebvs_hybrid.models"]
    found += [m.name for m in pkgutil.walk_packages([str(ROOT / "ebvs_hybrid")], "ebvs_hybrid.")]
    found += [m.name for m in pkgutil.walk_packages([str(ROOT / "models")], "ebvs_hybrid.models.")]
    return sorted(found)


def run(args, **kw) -> subprocess.CompletedProcess:
    p = subprocess.run(args, capture_output=True, text=True, **kw)
    assert p.returncode == 0, (args, p.stdout[-2000:], p.stderr[-2000:])
    return p


def fresh_environment(tmp_path: Path) -> Path:
    """A new venv holding the package's wheel alone; this environment's site-packages are on
    its path (as plain folders) for the dependencies. Returns its ``bin`` folder."""
    wheels, env = tmp_path / "wheels", tmp_path / "env"
    run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q", "-w", str(wheels)])
    (wheel,) = wheels.glob("ebvs_hybrid-*.whl")
    run([sys.executable, "-m", "venv", "--without-pip", str(env)])
    python = env / "bin" / "python"
    run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps", "--no-index", str(wheel)])
    site = run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"]).stdout.strip()
    ours = {sysconfig.get_path("purelib"), sysconfig.get_path("platlib")}
    (Path(site) / "dependencies.pth").write_text("".join(f"{p}\n" for p in sorted(ours)))
    return env / "bin"


def test_the_wheel_in_a_fresh_environment_imports_every_module_and_runs_the_cli(tmp_path):
    bin_dir = fresh_environment(tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {"PATH": str(bin_dir), "HOME": str(tmp_path), "MPLBACKEND": "Agg", "MPLCONFIGDIR": str(tmp_path / "mpl")}
    out = json.loads(run([str(bin_dir / "python"), "-c", CHILD], cwd=elsewhere, env=env).stdout)
    assert out["file"].startswith(str(tmp_path / "env")), out["file"]
    assert not [f for f in out["meta_path"] if "editable" in f.lower()], out["meta_path"]
    assert out["modules"] == source_modules()
    assert {"paper-5.1", "paper-5.2", "moving-target"} <= set(out["scenarios"])
    assert out["robot"] == "pa10"
    listing = run([str(bin_dir / "ebvs"), "scenarios"], cwd=elsewhere, env=env).stdout
    assert set(out["scenarios"]) == {line.split()[0] for line in listing.splitlines() if line.strip()}
