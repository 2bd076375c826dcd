"""Figures of the analysis results, each a function returning a :class:`matplotlib.figure.Figure`.

The result classes draw themselves through these modules: :meth:`ModalResult.plot
<tbmdyn.analysis.modal.ModalResult.plot>` (:mod:`.modal`), :meth:`CampbellResult.plot
<tbmdyn.analysis.resonance.CampbellResult.plot>` (:mod:`.campbell`) and :meth:`ResponseResult.plot
<tbmdyn.analysis.response.ResponseResult.plot>` (:mod:`.response`). Figures are built without
:mod:`matplotlib.pyplot` (no GUI backend, no global figure state) in the one style of
:mod:`tbmdyn.style`.

Units on the axes: frequencies in Hz, speeds in rpm, displacements in mm, rotations in mrad,
forces in kN, moments in kN·m.
"""
