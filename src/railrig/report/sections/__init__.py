"""The report's sections, one module each, holding that section's compute, HTML and PDF
functions in its ``SECTION`` (a :class:`~railrig.report.spec.SectionSpec`).

:data:`SECTIONS` lists them by name, in report order; the report builder reads this table, so
which sections exist does not depend on what was imported before.
"""

from __future__ import annotations

from . import (
    comfort,
    controllability,
    diagnosis,
    evaluation,
    frf,
    identification,
    model,
    modes,
    replication,
    rotation,
    stochastic,
    summary,
    twist,
)

__all__ = ["SECTIONS"]

SECTIONS = (
    summary.SECTION,
    model.SECTION,
    modes.SECTION,
    frf.SECTION,
    controllability.SECTION,
    stochastic.SECTION,
    comfort.SECTION,
    twist.SECTION,
    rotation.SECTION,
    replication.SECTION,
    identification.SECTION,
    diagnosis.SECTION,
    evaluation.SECTION,
)
"""The built-in sections in report order (their ``order`` fields ascending)."""
