"""Reports of a model: one self-contained HTML file (and a static PDF) a person can take to a
design review.

>>> import railrig
>>> from railrig.report import build_report
>>> report = build_report(railrig.load_model("wheelset"), analyses=["modes"])
>>> [s.name for s in report.sections]
['summary', 'model', 'modes']

``report.write_html("wheelset.html")`` writes the HTML, ``report.write_pdf("wheelset.pdf")``
the PDF (both atomically).  Each section is one module of :mod:`railrig.report.sections`
(its compute, HTML and PDF functions); the shared drawing primitives are in
:mod:`railrig.report.html` and :mod:`railrig.report.pdf`; see :mod:`railrig.report.builder`.
"""

from __future__ import annotations

from .analysis import ModalReach, frequency_grid, modal_reach, peak_modes
from .builder import (
    Report,
    available_sections,
    build_report,
    default_channels,
    registered_sections,
)
from .context import ReportContext
from .geometry import Scene, box_dimensions, build_scene
from .spec import RenderedSection, SectionSpec

__all__ = [
    "Report",
    "ReportContext",
    "build_report",
    "SectionSpec",
    "RenderedSection",
    "available_sections",
    "registered_sections",
    "default_channels",
    "Scene",
    "build_scene",
    "box_dimensions",
    "ModalReach",
    "modal_reach",
    "frequency_grid",
    "peak_modes",
]
