"""``ibvs``: classical image-based visual servoing, always ON (the baseline; eq. 1)."""

from ebvs_hybrid.hybrid.modes import Mode  # noqa: F401 - the flows a plug-in may name
from ebvs_hybrid.hybrid.strategies.base import StrategyPlugin

IBVS = StrategyPlugin(
    "ibvs", None, "IBVS (always ON)", "tab:gray", "--", help="classical IBVS on every image", marker="s"
)
