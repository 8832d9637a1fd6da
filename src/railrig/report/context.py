"""What the report's sections share: the model, its system, modes, schematic and the chosen
channels (:class:`ReportContext`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from ..analysis.modal import ModalResult, modal_analysis
from ..analysis.structure import StructureResult, structure_analysis
from ..equations.statespace import StateSpace, state_space
from ..model import Model
from .analysis import ModalReach, frequency_grid, modal_reach
from .geometry import Scene, body_motion, build_scene, mode_display_scale

__all__ = ["ReportContext"]


@dataclass(eq=False)
class ReportContext:
    """What sections share: the model, its system, modes, schematic and chosen channels.

    Heavy pieces (state space, modal analysis, reach) are computed once, on first use.
    ``channels`` are ``(input, output)`` label pairs for the Bode plots (``channels_given``:
    chosen by the user rather than :func:`default_channels`); ``figures`` collects plotly
    figures (``div id -> figure dict``) placed by the HTML sections.  ``track_class``,
    ``recording``, ``diagnoser`` and ``payload`` (kg) serve the sections "where run"
    (:mod:`railrig.report.sections`); ``evaluation`` (a
    :class:`~railrig.diagnosis.protocol.ProtocolResult`) serves the evaluation section.
    """

    model: Model
    channels: tuple[tuple[str, str], ...]
    speed: float | None = None
    figures: dict[str, dict] = field(default_factory=dict)
    channels_given: bool = False
    track_class: int = 5
    recording: Any = None
    diagnoser: Any = None
    payload: float | None = None
    evaluation: Any = None

    @cached_property
    def system(self) -> StateSpace:
        return state_space(self.model, speed=self.speed)

    @cached_property
    def modal(self) -> ModalResult:
        return modal_analysis(self.system)

    @cached_property
    def scene(self) -> Scene:
        return build_scene(self.model)

    @cached_property
    def structure(self) -> StructureResult:
        """:func:`railrig.analysis.structure.structure_analysis` of the system (may raise
        :class:`~railrig.errors.AnalysisError`)."""
        return structure_analysis(self.system)

    @cached_property
    def reach(self) -> ModalReach:
        return modal_reach(self.structure)

    @cached_property
    def frequency(self) -> np.ndarray:
        return frequency_grid(self.modal)

    @cached_property
    def mode_motions(self) -> list[dict[str, Any]]:
        """Per mode: number, frequency, damping, label and body motions for the front-end."""
        out = []
        for m in self.modal.modes:
            motion = body_motion(self.model, self.modal.dofs, m.shape)
            scale = mode_display_scale(self.scene, self.model, motion)
            out.append({
                "number": m.number, "f_n": m.natural_frequency_hz,
                "f_d": m.damped_frequency_hz, "zeta": m.damping_ratio, "label": m.label,
                "scale": scale, "share": dict(m.kinetic_by_body),
                "motion": {b: [t.real.tolist(), t.imag.tolist(), th.real.tolist(),
                               th.imag.tolist()] for b, (t, th) in motion.items()},
            })
        return out
