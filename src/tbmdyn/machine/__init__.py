"""The machine description: schema with units and provenance, loading, derived quantities."""

from tbmdyn.machine.derived import Derived, derive
from tbmdyn.machine.loader import load_machine
from tbmdyn.machine.schema import Machine

__all__ = ["Derived", "Machine", "derive", "load_machine"]
