"""Traffic classes and the drive cycles that stand for them (Table 5 of the paper).

Each segment of a network has one traffic class. A class is represented by a standard drive cycle,
which fixes the class's average speed (and so a segment's travel time) and selects the vehicle's
conversion factor for the segment.
"""

from __future__ import annotations

import numpy as np

#: Traffic classes in code order: a network stores ``CLASSES.index(name)`` per segment.
CLASSES: tuple[str, ...] = ("low", "average", "heavy")

#: The drive cycle that represents each class, in code order.
DRIVE_CYCLES: tuple[str, ...] = ("HWFET", "UDDS", "NYCC")

#: Average speed of each class's drive cycle in mph, in code order (Table 5).
SPEED_MPH: np.ndarray = np.array([48.28, 19.58, 7.05])
SPEED_MPH.setflags(write=False)

METRES_PER_MILE = 1609.344
