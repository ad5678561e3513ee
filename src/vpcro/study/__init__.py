"""The VPCRO study: every pair of a network, every vehicle and strategy, and its report."""

from .output import write_study
from .results import Case, Sample, StudyResult
from .run import make_cases, pick_origins, run_study

__all__ = ["Case", "Sample", "StudyResult", "make_cases", "pick_origins", "run_study",
           "write_study"]
