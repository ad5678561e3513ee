"""The VPCRO study: every pair of a network, every vehicle and strategy, and its report."""

from .cases import Case, make_cases
from .output import (
    StudyCallbacks,
    StudyOptions,
    WrittenStudy,
    run_and_write_study,
    write_study,
)
from .periods import compared_periods
from .results import BatteryReach, Sample, StudyResult, TollStudy
from .run import pick_origins, run_study
from .samples import make_sample
from .summary import Summary
from .tolls import CompareTolls, compared_tolls

__all__ = ["BatteryReach", "Case", "CompareTolls", "Sample", "StudyCallbacks", "StudyOptions",
           "StudyResult", "Summary", "TollStudy", "WrittenStudy", "compared_periods",
           "compared_tolls", "make_cases", "make_sample", "pick_origins", "run_and_write_study",
           "run_study", "write_study"]
