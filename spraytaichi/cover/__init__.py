"""Gun configuration covers (thesis chapter 2): `plan_cover(surface, gun, vertex_target, CoverOptions(...))`."""

from .objective import CoverProblem, CoverWeights
from .planner import CoverError, CoverOptions, CoverResult, CoverWarning, plan_cover

__all__ = ["CoverError", "CoverOptions", "CoverProblem", "CoverResult", "CoverWarning", "CoverWeights", "plan_cover"]
