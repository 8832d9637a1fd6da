"""A report section (:class:`SectionSpec`: its compute, HTML and PDF functions) and a computed
one (:class:`RenderedSection`)."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .context import ReportContext

__all__ = ["SectionSpec", "RenderedSection"]


@dataclass(frozen=True)
class SectionSpec:
    """A report section: ``compute(ctx) -> data | None`` (``None``: nothing to show for this
    model), ``html(ctx, data) -> str`` (an HTML fragment, model-supplied text escaped) and
    ``pdf(ctx, data, pages)`` (adds matplotlib figures to a
    :class:`~matplotlib.backends.backend_pdf.PdfPages`, or ``None``: no PDF pages).

    ``requires`` names a module the section needs (included only when it imports);
    ``default``: included when the report is given no list of analyses; ``always``: whatever
    the list says; ``order``: position in the report (ascending).
    """

    name: str
    title: str
    compute: Callable[[ReportContext], Any]
    html: Callable[[ReportContext, Any], str]
    pdf: Callable[[ReportContext, Any, Any], None] | None
    requires: str | None = None
    default: bool = True
    always: bool = False
    order: int = 100

    def importable(self) -> bool:
        """True when the module this section needs can be imported (or it needs none)."""
        if self.requires is None:
            return True
        try:
            importlib.import_module(self.requires)
        except ImportError:
            return False
        return True


@dataclass(frozen=True)
class RenderedSection:
    """A section's name, title and data (``data`` is what its ``compute`` returned) and the
    :class:`SectionSpec` that renders it."""

    name: str
    title: str
    data: Any
    spec: SectionSpec | None = field(default=None, repr=False, compare=False)
