"""The report: a static table of sections, each computed from a shared context and rendered to
HTML and PDF.

Each section is one module of :mod:`railrig.report.sections` holding its compute, HTML and PDF
functions in a :class:`~railrig.report.spec.SectionSpec`; the package lists them by name
(:data:`railrig.report.sections.SECTIONS`), so the list does not depend on what was imported
before.  A section that needs another railrig module names it in ``requires``; the section is
included only when that module imports and the section was requested (``analyses``).  Further
sections are passed to :func:`build_report` as ``extra_sections``.
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import LabelError
from ..io import atomic_path, atomic_write_text
from ..model import Model
from .context import ReportContext
from .sections import SECTIONS
from .spec import RenderedSection, SectionSpec

__all__ = ["Report", "available_sections", "registered_sections", "build_report",
           "default_channels"]


def registered_sections(extra: Sequence[SectionSpec] = ()) -> dict[str, SectionSpec]:
    """Every built-in section (and ``extra``), importable or not, in report order."""
    specs = sorted([*SECTIONS, *extra], key=lambda s: (s.order, s.name))
    return {s.name: s for s in specs}


def available_sections(extra: Sequence[SectionSpec] = ()) -> dict[str, SectionSpec]:
    """Every built-in section (and ``extra``) whose module imports, in report order."""
    return {n: s for n, s in registered_sections(extra).items() if s.importable()}


def default_channels(model: Model, limit: int = 6) -> tuple[tuple[str, str], ...]:
    """The Bode channels when none are chosen: the first input to the first ``limit``
    outputs (none when the model has no inputs or outputs)."""
    if not model.inputs or not model.outputs:
        return ()
    first = model.inputs[0].name
    return tuple((first, o.name) for o in model.outputs[:limit])


def _check_channels(model: Model, channels) -> tuple[tuple[str, str], ...]:
    """``channels`` (``"INPUT:OUTPUT"`` strings or pairs) as checked ``(input, output)``
    pairs; :class:`~railrig.errors.LabelError` naming the valid inputs/outputs otherwise."""
    ins = [i.name for i in model.inputs]
    outs = [o.name for o in model.outputs]
    checked = []
    for ch in channels:
        if isinstance(ch, str):
            if ":" not in ch:
                raise LabelError(f"channel '{ch}': expected INPUT:OUTPUT, e.g. "
                                 f"'{ins[0] if ins else 'F_z'}:{outs[0] if outs else 'z'}'")
            a, b = ch.split(":", 1)
        else:
            a, b = ch
        if a not in ins:
            raise LabelError(f"channel '{a}:{b}': unknown input '{a}'; expected one of "
                             + (", ".join(ins) or "(the model has no inputs)"))
        if b not in outs:
            raise LabelError(f"channel '{a}:{b}': unknown output '{b}'; expected one of "
                             + (", ".join(outs) or "(the model has no outputs)"))
        checked.append((a, b))
    return tuple(checked)


@dataclass(frozen=True, eq=False)
class Report:
    """A built report: its sections (with data) and the shared context.

    Render with :meth:`to_html` / :meth:`write_html` (one self-contained file) and
    :meth:`write_pdf` (static, for archiving).
    """

    context: ReportContext
    sections: tuple[RenderedSection, ...]
    created: str
    skipped: tuple[str, ...] = ()

    @property
    def model(self) -> Model:
        return self.context.model

    def section(self, name: str) -> RenderedSection:
        """The section called ``name``."""
        for s in self.sections:
            if s.name == name:
                return s
        raise LabelError(f"no section '{name}' in this report; it has "
                         + ", ".join(s.name for s in self.sections))

    def to_html(self) -> str:
        """The report as one self-contained HTML document (no external resources)."""
        from .html import render_html

        return render_html(self.context, self.sections, self.created, self.skipped)

    def write_html(self, path: str | Path) -> Path:
        """Write :meth:`to_html` to ``path`` atomically; returns the path."""
        atomic_write_text(path, self.to_html())
        return Path(path)

    def write_pdf(self, path: str | Path) -> Path:
        """Write the static PDF version to ``path`` atomically; returns the path."""
        from .pdf import render_pdf

        with atomic_path(path) as tmp:
            render_pdf(self.context, self.sections, tmp)
        return Path(path)


def build_report(model: Model, *, analyses: Sequence[str] | None = None,
                 channels: Sequence[str | tuple[str, str]] | None = None,
                 speed: float | None = None, track_class: int = 5,
                 recording: str | Path | Any | None = None,
                 diagnoser: str | Path | Any | None = None,
                 payload: float | None = None,
                 evaluation: str | Path | Any | None = None,
                 extra_sections: Sequence[SectionSpec] = ()) -> Report:
    """Compute everything a report shows.

    Parameters
    ----------
    model : Model
    analyses : sequence of str, optional
        Section names to include (see :func:`available_sections`); ``None`` takes every
        section marked default.  The summary and model sections are always included.
    channels : sequence of ``"INPUT:OUTPUT"`` or ``(input, output)``, optional
        Bode-plot channels; default :func:`default_channels`.
    speed : float, optional
        Running speed, m/s, passed to the state space; also the speed imitated by the
        stochastic and comfort sections (default 160 km/h there).
    track_class : int
        FRA/AAR track class of the stochastic section (5 or 6).
    recording : path or xarray.Dataset, optional
        A recording (:mod:`railrig.identification.recordings` layout) for the identification section
        (instead
        of its short simulated test) and the one the diagnosis section diagnoses.
    diagnoser : path or diagnoser, optional
        A diagnoser saved by ``railrig train`` (or loaded); adds the diagnosis section.
    payload : float, optional
        Payload, kg, of the diagnosed run (default: the recording's ``payload_kg``).
    evaluation : path, dict or ProtocolResult, optional
        A diagnosis evaluation: the result of
        :func:`railrig.diagnosis.protocol.run_protocol`, its ``to_dict()`` or the JSON file
        ``railrig evaluate ... -o FILE.json`` writes; adds the evaluation section.
    extra_sections : sequence of SectionSpec
        Sections beyond the built-in ones (placed by their ``order``).

    With ``diagnoser`` the diagnosis section is included, with a ``recording`` but no
    diagnoser the identification section, and with ``evaluation`` the evaluation section,
    whatever ``analyses`` says.

    Returns
    -------
    Report

    Raises
    ------
    LabelError
        Unknown section, input or output names (the message lists the valid ones).
    """
    known = registered_sections(extra_sections)
    specs = available_sections(extra_sections)
    wanted: list[str] = []
    if analyses is not None:
        wanted = [a.strip() for a in analyses if a.strip()]
        unknown = [a for a in wanted if a not in known]
        if unknown:
            raise LabelError(f"unknown analysis {', '.join(map(repr, unknown))}; expected "
                             "one of " + ", ".join(n for n in known if not known[n].always))
    implied = {"diagnosis"} if diagnoser is not None else (
        {"identification"} if recording is not None else set())
    if evaluation is not None:
        implied.add("evaluation")
    skipped = tuple(dict.fromkeys(a for a in [*wanted, *sorted(implied)] if a not in specs))
    chosen = _check_channels(model, channels) if channels else default_channels(model)
    ctx = ReportContext(model, chosen, speed, channels_given=bool(channels),
                        track_class=track_class, recording=recording, diagnoser=diagnoser,
                        payload=payload, evaluation=evaluation)
    rendered = []
    for name, spec in specs.items():
        include = spec.always or name in implied or (
            spec.default if analyses is None else name in wanted)
        if not include:
            continue
        data = spec.compute(ctx)
        if data is not None:
            rendered.append(RenderedSection(name, spec.title, data, spec))
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    return Report(ctx, tuple(rendered), stamp, skipped)
