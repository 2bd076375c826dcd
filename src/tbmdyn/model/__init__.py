"""Model layer: the general body/link model (:mod:`.system`) and the TBM builder (:mod:`.tbm`)."""

from tbmdyn.model.system import (
    Body,
    Dof,
    LinearLink,
    Link,
    Matrices,
    Model,
    Spring,
    TorsionSpring,
    rayleigh_coefficients,
)

__all__ = ["Body", "Dof", "LinearLink", "Link", "Matrices", "Model", "Spring", "TorsionSpring",
           "rayleigh_coefficients"]
