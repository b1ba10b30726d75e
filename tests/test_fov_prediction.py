"""The CasADi-planned blind-zone path of predict-fov."""

import numpy as np
import pytest
from helpers import as_from_a_terminal

import ebvs_hybrid
from ebvs_hybrid.model import geometry as sm
from ebvs_hybrid.servo.fov_prediction import FovPredictor
from ebvs_hybrid.servo.prediction import FeaturePredictor
from ebvs_hybrid.servo.vvs import estimate_pose


@pytest.fixture(scope="module")
def setting(paper52):
    cMo_e = estimate_pose(paper52.camera, paper52.P_o, paper52.s_star).cMo
    return paper52, cMo_e


def test_same_end_points_as_the_straight_line(setting):
    sc, cMo_e = setting
    cMo_s = sm.transl(0.05, -0.03, 0.08) @ cMo_e
    p = FovPredictor(sc.camera, sc.P_o, cMo_s, cMo_e, 0.4, sc.regions)
    np.testing.assert_allclose(p.pose(0.0), cMo_s, atol=1e-9)
    np.testing.assert_allclose(p.features(60.0), sc.s_star, atol=1e-6)


def test_straight_line_kept_when_it_has_the_margin(setting):
    sc, cMo_e = setting
    cMo_s = sm.transl(0.0, 0.0, 0.02) @ cMo_e  # a small approach: features stay central
    p = FovPredictor(sc.camera, sc.P_o, cMo_s, cMo_e, 0.4, sc.regions)
    line = FeaturePredictor(sc.camera, sc.P_o, cMo_s, cMo_e, 0.4)
    assert not p.planned
    for tau in (0.1, 0.3, 1.0):
        np.testing.assert_allclose(p.features(tau), line.features(tau), atol=1e-12)


def test_planned_path_keeps_the_margin_the_straight_line_loses(setting):
    sc, cMo_e = setting
    # On the paper's geometry the straight line is benign (it dips ~26 px at worst from
    # starts found by search); ask for 80 px beyond the band, which this start's straight
    # path (a 92° turn about the optical axis) breaks mid-way while both ends keep it.
    cMo_s = sm.transl(0.146, 0.118, 0.081) @ sm.rpy2tr(-0.295, -0.271, 1.603) @ cMo_e
    line = FeaturePredictor(sc.camera, sc.P_o, cMo_s, cMo_e, 0.4)
    p = FovPredictor(sc.camera, sc.P_o, cMo_s, cMo_e, 0.4, sc.regions, margin_px=80.0)
    assert p.straight_margin_px < sc.regions.band + 80
    assert p.planned
    assert p.planned_margin_px > p.straight_margin_px + 1.0
    # The planned path meets the ramped requirement at every waypoint (to IPOPT's tolerance).
    assert np.all(p._waypoint_margins()[1:] >= p._required()[1:] - 1e-3)
    assert line.features(0.0) == pytest.approx(p.features(0.0))


@pytest.mark.parametrize("engine", ["continuous", "sampled"])
def test_predict_fov_runs_the_paper_scenarios(engine):
    r = ebvs_hybrid.simulate("paper-5.2", strategy="predict-fov", engine=engine)
    assert r.outcome == "converged" and r.metrics["off_intervals"] == 1
    assert "fov_margin_gain_px" in r.diagnostics


# A Ctrl-C while IPOPT plans: CasADi catches it and IPOPT stops as failed; the planner's
# fallback for failed solves must not keep the straight line and run on. The SIGINT is sent
# by the process to itself 20 ms into each real solve (the solve takes ~0.3 s), so it lands
# inside IPOPT every time; the status IPOPT ended with is printed to stdout.
_INTERRUPT_IN_IPOPT = """
import os, signal, sys, threading
import casadi
solve = casadi.Opti.solve
def interrupted_solve(self):
    threading.Timer(0.02, os.kill, (os.getpid(), getattr(signal, os.environ["SIGNAL"]))).start()
    try:
        return solve(self)
    finally:
        print("ipopt:", self.stats()["return_status"], flush=True)
casadi.Opti.solve = interrupted_solve
from ebvs_hybrid.cli.main import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("sig, status, line", [("SIGINT", 130, "interrupted"), ("SIGTERM", 143, "terminated")])
def test_ctrl_c_in_the_planner_stops_the_command(tmp_path, sig, status, line):
    import os
    import subprocess
    import sys

    out = tmp_path / "run"
    argv = ["simulate", "paper-5.1", "--strategy", "predict-fov", "--engine", "sampled", "--out", str(out)]
    env = {**os.environ, "SIGNAL": sig}
    cmd = [sys.executable, "-c", _INTERRUPT_IN_IPOPT, *argv]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env, preexec_fn=as_from_a_terminal)
    assert "ipopt: NonIpopt_Exception_Thrown" in p.stdout  # IPOPT caught the signal...
    assert p.returncode == status and p.stderr == f"ebvs: {line}\n"  # ...and the command stopped, in one line
    assert not out.exists() or not any(out.iterdir())


def test_a_failed_solve_without_a_signal_stays_a_failed_solve():
    """No signal: an infeasible problem is IPOPT's RuntimeError (the planner's fallback), and
    the signal handlers are the ones of before."""
    import signal

    import casadi as ca

    from ebvs_hybrid.servo.fov_prediction import solve_interruptible

    opti = ca.Opti()
    x = opti.variable()
    opti.subject_to(x >= 1)
    opti.subject_to(x <= 0)  # infeasible
    opti.minimize(x**2)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    with pytest.raises(RuntimeError):
        solve_interruptible(opti)
    assert opti.stats()["return_status"] == "Infeasible_Problem_Detected"
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before
