"""What every benchmark script prints alike: the machine's state and the verdict on its targets."""

from __future__ import annotations

import os
import platform

import numpy as np
import scipy

import vpcro


def machine_state() -> list[str]:
    """Interpreter, cores, load average and library versions, one fact a line."""
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("n/a",) * 3
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return [
        f"python {platform.python_version()} on {platform.machine()} ({platform.system()} "
        f"{platform.release()}), os.cpu_count() = {os.cpu_count()} (usable {cpus})",
        f"load average (1/5/15 min) = {' / '.join(f'{x:.2f}' for x in load)}",
        f"numpy {np.__version__}, scipy {scipy.__version__}, vpcro {vpcro.__version__}",
        "OPENBLAS_CORETYPE = " + (repr(os.environ["OPENBLAS_CORETYPE"])
                                  if "OPENBLAS_CORETYPE" in os.environ else "not set"),
    ]


def verdict(failures: list[str], *, no_fail: bool) -> int:
    """Print the missed targets (or that all were met); the exit status: 2 when one was missed,
    unless ``no_fail``."""
    if failures:
        print("\nMISSED TARGETS:\n  " + "\n  ".join(failures))
        return 0 if no_fail else 2
    print("\nall targets met")
    return 0
