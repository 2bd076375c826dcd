"""tbmdyn: coupled vibration of a hard-rock TBM host system.

Layers, from the inside out (dependencies point one way, inwards):

* :mod:`tbmdyn.machine`    - the machine description: validated parameters, units, provenance.
* :mod:`tbmdyn.model`      - the general rigid-body/link model and its assembly; the TBM builder.
* :mod:`tbmdyn.excitation` - cutter forces, geology, time-varying gear mesh stiffness.
* :mod:`tbmdyn.analysis`   - static, modal, resonance, time response, sweeps.
* :mod:`tbmdyn.output`     - plots, report; :mod:`tbmdyn.cli` is the command line.
"""

__version__ = "0.1.0"

from tbmdyn.errors import InputError

__all__ = ["InputError", "__version__"]
