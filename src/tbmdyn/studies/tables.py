"""The paper's study inputs: Tables 5 and 6, the engineering speeds of §4.2, the gear layouts."""

from __future__ import annotations

import numpy as np

from tbmdyn.machine.schema import PAPER_PINION_AZIMUTHS_DEG

__all__ = ["ENGINEERING_SPEEDS_RPM", "LAYOUTS", "SPEED_SWEEP_RPM", "TABLE5", "TABLE6", "UNEVEN_AZIMUTHS_DEG",
           "UNIFORM_AZIMUTHS_DEG"]

TABLE5 = (  # center block %, center block kg, split %, split kg   [T5]
    (40.0, 25600.0, 15.0, 9600.0),
    (45.0, 28800.0, 13.75, 8800.0),
    (50.0, 32000.0, 12.5, 8000.0),
    (55.0, 35200.0, 11.25, 7200.0),
    (60.0, 38400.0, 10.0, 6400.0),
)
TABLE6 = (  # name, shaft length m, torsional stiffness N*m/rad   [T6]
    ("solid short", 0.5, 8.90e7),
    ("solid long", 8.5, 5.23e6),
    ("hollow long", 8.5, 4.09e6),
)
ENGINEERING_SPEEDS_RPM = (1.44, 2.7, 4.0, 5.44, 6.85)  # [§4.2]
SPEED_SWEEP_RPM = tuple(float(v) for v in np.round(np.arange(1.0, 7.0 + 1e-9, 0.25), 6))
UNIFORM_AZIMUTHS_DEG = tuple(45.0 * k for k in range(8))
UNEVEN_AZIMUTHS_DEG = (15.0, 60.0, 100.0, 165.0, 200.0, 250.0, 290.0, 345.0)
"""[assumed] An example of an uneven layout (the paper's Fig. 13 gives no azimuths)."""
LAYOUTS = {"uniform": UNIFORM_AZIMUTHS_DEG, "symmetric": tuple(PAPER_PINION_AZIMUTHS_DEG),
           "uneven": UNEVEN_AZIMUTHS_DEG}
