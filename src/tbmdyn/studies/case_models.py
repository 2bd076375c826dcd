"""The machines and compiled models of a worker's sweep cases, made once where cases share them.

Every case of a sweep is its base machine with the case's ``PATH=VALUE`` overrides. In a
worker (this process, a pool process or a Dask worker) :func:`case_models` keeps, for the base
of the cases it runs (a sweep's payloads carry the base as
:func:`~tbmdyn.machine.loader.machine_data`):

* the validated base machine, from :func:`~tbmdyn.studies.modal_fast.fast_path_for` (validated
  once, not once per case); a case's machine is :func:`~tbmdyn.studies.modal_fast.apply_case` on
  it (only the overridden fields validated; the other sections stay the base's objects), and its
  load seed set the same way;
* the base's compiled model (:func:`tbmdyn.api.build`), reused for every case whose bodies and
  links are the base's (no value a body or link builder reads differs:
  :meth:`~tbmdyn.studies.modal_fast.ModalFastPath.same_structure`) and whose ``damping`` section
  is the base's: a case of another speed, load seed, geology or solver setting. The reused model
  carries the case's machine and derived quantities (:func:`dataclasses.replace`), so it is what
  :func:`tbmdyn.api.build` of the case would give, array for array. A case that changes a mass,
  a stiffness, the damping or the layout gets its own :func:`tbmdyn.api.build`.

With ``full_rate=True`` (every time metric is a full-rate DOF statistic,
:func:`~tbmdyn.studies.metrics.full_rate_only`) the machines integrate with
``solver.output_filter = "none"``: such metrics come from the statistics the kernel accumulates
over every step, which do not depend on how the output samples are decimated, so the FIR
anti-alias filter of the kept samples (about 0.75 of the kernel's own cost per step at the
default ``output_every = 10``) is skipped and the metrics stay bitwise the same.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

from tbmdyn import api
from tbmdyn.machine.derived import derive
from tbmdyn.machine.schema import Machine
from tbmdyn.model.tbm import TBMModel
from tbmdyn.studies.cases import case_machine
from tbmdyn.studies.modal_fast import ModalFastPath, apply_case, fast_path_for

__all__ = ["CaseModels", "case_models", "without_output_filter"]


def without_output_filter(machine: Machine) -> Machine:
    """``machine`` with ``solver.output_filter = "none"`` (itself if already so); the other
    sections are ``machine``'s objects."""
    if machine.solver.output_filter == "none":
        return machine
    return machine.model_copy(update={"solver": machine.solver.model_copy(update={"output_filter": "none"})})


class CaseModels:
    """The case machines and models of one base machine (see the module docstring).

    Parameters
    ----------
    fast : ModalFastPath
        The base's fast path (:func:`~tbmdyn.studies.modal_fast.fast_path_for`): its validated
        base machine and the values its bodies and links are built from.
    full_rate : bool
        Integrate without the output filter (the metrics read full-rate statistics only).
    """

    def __init__(self, fast: ModalFastPath, full_rate: bool):
        self.fast = fast
        self.full_rate = full_rate
        self.base = without_output_filter(fast.base) if full_rate else fast.base
        self._base_model: TBMModel | None = None
        self.built = 0
        """Models compiled so far (the base's included); the others were the base's, reused."""

    def machine(self, base_data: dict[str, Any], overrides: Sequence[str], seed: int | None = None) -> Machine:
        """The case's machine (with load seed ``seed`` if given); a bad case raises the error
        :func:`~tbmdyn.studies.cases.case_machine` raises."""
        texts = list(overrides)
        machine = apply_case(self.base, texts)
        if machine is None:  # not by assignment: the general path (validates, or says why not)
            machine = case_machine(base_data, texts)
            if self.full_rate:
                machine = without_output_filter(machine)
        if seed is not None and int(machine.loads.seed) != int(seed):
            machine = machine.model_copy(update={"loads": machine.loads.model_copy(update={"seed": int(seed)})})
        return machine

    def model(self, machine: Machine) -> TBMModel:
        """The compiled model of a case's machine: the base's, carrying this machine, when the
        case has the base's bodies, links and damping; else its own :func:`tbmdyn.api.build`."""
        d = derive(machine)
        same_damping = machine.damping is self.base.damping or machine.damping == self.base.damping
        if same_damping and self.fast.same_structure(machine, d):
            return dataclasses.replace(self.base_model(), machine=machine, derived=d)
        self.built += 1
        return api.build(machine)

    def base_model(self) -> TBMModel:
        """The base machine's compiled model (built on first use)."""
        if self._base_model is None:
            self._base_model = api.build(self.base)
            self.built += 1
        return self._base_model


_LAST: list[tuple[ModalFastPath, bool, CaseModels]] = []
"""The last base's :class:`CaseModels` per ``full_rate`` (a sweep's cases share one base)."""


def case_models(base_data: dict[str, Any], *, full_rate: bool) -> CaseModels:
    """The :class:`CaseModels` of the base machine ``base_data`` (its
    :func:`~tbmdyn.machine.loader.machine_data`), kept for the next cases of the same base in
    this process."""
    fast = fast_path_for(base_data)
    for kept_fast, kept_rate, models in _LAST:
        if kept_fast is fast and kept_rate == full_rate:
            return models
    models = CaseModels(fast, full_rate)
    _LAST[:] = [entry for entry in _LAST if entry[0] is fast and entry[1] != full_rate] + [(fast, full_rate, models)]
    return models
