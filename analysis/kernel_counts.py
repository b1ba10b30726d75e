"""The instruction counts of the compiled kernels (CasADi's ``n_instructions()``) for each
paper scenario and strategy: the frame kernel (``CasadiKernel.function``) and the flow
kernel's ``point``, ``step`` and ``dense`` (``flow_library.trace``), traced afresh (no C
compile). A new option must not grow the counts of the specs that do not use it::

    python analysis/kernel_counts.py [strategy ...]     # default: hold odometry predict-fov
"""

from __future__ import annotations

import os
import sys

os.environ["EBVS_JIT"] = "0"  # trace only

import ebvs_hybrid
from ebvs_hybrid.engines.codegen.flow_kernel import ContinuousSpec
from ebvs_hybrid.engines.codegen.flow_library import trace
from ebvs_hybrid.engines.codegen.frame_kernel import CasadiKernel, KernelSpec
from ebvs_hybrid.engines.compiled_coverage import odometry_flow, planned_waypoints
from ebvs_hybrid.hybrid.automaton import Automaton


def main(strategies) -> int:
    for name in ("paper-5.1", "paper-5.2"):
        sc = ebvs_hybrid.load_scenario(name)
        for strategy in strategies:
            aut = Automaton(sc, strategy)
            frame = CasadiKernel(
                KernelSpec.from_scenario(sc, odometry=odometry_flow(aut), planned=planned_waypoints(aut))
            )
            point, step, dense = trace(ContinuousSpec.from_automaton(aut))
            counts = [f.n_instructions() for f in (point, step, dense)]
            print(f"{name} {strategy:12s} frame {frame.function.n_instructions()}  flow {'/'.join(map(str, counts))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:] or ["hold", "odometry", "predict-fov"]))
