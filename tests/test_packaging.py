"""A plain, non-editable install carries the model files inside the wheel."""

import subprocess
import sys


def test_wheel_ships_models(tmp_path):
    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    wheel_dir, target = tmp_path / "w", tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(root), "--no-deps", "-q", "-w", str(wheel_dir)],
        check=True,
        capture_output=True,
    )
    (wheel,) = wheel_dir.glob("ebvs_hybrid-*.whl")
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target), str(wheel)],
        check=True,
        capture_output=True,
    )
    code = (
        "import ebvs_hybrid, sys; from ebvs_hybrid.scenario.definition import scenario_names, load_scenario;"
        f"assert ebvs_hybrid.__file__.startswith({str(target)!r}), ebvs_hybrid.__file__;"
        "assert {'paper-5.1', 'paper-5.2'} <= set(scenario_names());"
        "print(load_scenario('paper-5.2').robot.name)"
    )
    p = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={"PYTHONPATH": str(target), "PATH": ""},
    )
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "pa10"
