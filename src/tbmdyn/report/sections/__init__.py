"""The sections of the report, one module each; every ``*_section`` returns the section's HTML.

Each takes the :class:`~tbmdyn.report.html.Page` it writes its figures and data into and the
result objects as the API returns them (:class:`tbmdyn.api.ModalReport`,
:class:`tbmdyn.analysis.response.ResponseResult`, :class:`tbmdyn.studies.StudyResult`).
"""
