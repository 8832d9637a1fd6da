"""The local viewer: a small HTTP server (standard library) with JSON endpoints and a static
front-end.

It serves only the model's own results and a fixed list of static files (the page, its script
and style, the schematic renderer, plotly.js from the installed plotly package): no directory
listing, no file paths from the request, nothing fetched from elsewhere.  It binds to
``127.0.0.1`` unless told otherwise.

Endpoints (all JSON, SI units, frequency in Hz):

``GET /api/model``
    name, summary, schematic (:meth:`Scene.to_dict`), inputs, outputs, editable parameters
    (``{path: value}`` of the base model) and the current changes.
``GET /api/modes``
    the oscillatory modes: number, ``f_n``, ``f_d``, ``zeta``, label, kinetic energy by body,
    display motion (see :mod:`railrig.report.geometry`).
``GET /api/frf?input=NAME&output=NAME``
    ``frequency`` (Hz), ``magnitude`` (output unit per input unit), ``phase_deg``, ``units``,
    natural frequencies and the modes that make the peaks.
``POST /api/parameters``
    body ``{"set": {path: value, ...}}`` adds changes, ``{"reset": true}`` removes them all;
    the model is rebuilt and the modes recomputed; returns ``/api/modes`` and the schematic.
    A bad path or value gives status 400 with ``{"error": message}``.
"""

from __future__ import annotations

import json
import math
import threading
from functools import lru_cache
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any
from urllib.parse import parse_qs, urlparse

import numpy as np

from ..errors import AnalysisError, InputError, LabelError, ModelError
from ..model import Model
from ..model.paths import parameter_paths
from ..report.analysis import frf_matrix, peak_modes
from ..report.context import ReportContext

__all__ = ["ViewerState", "serve", "start_in_thread"]

STATIC = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/index.html": ("index.html", "text/html; charset=utf-8"),
    "/static/app.js": ("app.js", "text/javascript; charset=utf-8"),
    "/static/scene.js": ("scene.js", "text/javascript; charset=utf-8"),
    "/static/viewer.css": ("viewer.css", "text/css; charset=utf-8"),
}
MAX_BODY = 1 << 16  # bytes accepted in a POST: parameter changes are tiny


@lru_cache(maxsize=8)
def _static(name: str) -> bytes:
    return resources.files("railrig.viewer").joinpath(f"static/{name}").read_bytes()


@lru_cache(maxsize=1)
def _plotly() -> bytes:
    from plotly.offline import get_plotlyjs

    return get_plotlyjs().encode("utf-8")


class ViewerState:
    """The model being viewed, its parameter changes and the results derived from them.

    Thread-safe: requests run in threads; a lock guards the current context.
    """

    def __init__(self, model: Model, speed: float | None = None) -> None:
        self.base = model
        self.speed = speed
        self.changes: dict[str, float] = {}
        self._lock = threading.Lock()
        self._ctx = self._context(model)
        self._base_modal = self._ctx.modal

    def _context(self, model: Model) -> ReportContext:
        ctx = ReportContext(model, (), self.speed)
        _ = ctx.modal  # compute now, so that errors surface at the change that caused them
        return ctx

    @property
    def context(self) -> ReportContext:
        with self._lock:
            return self._ctx

    def model_info(self) -> dict[str, Any]:
        ctx = self.context
        m = ctx.model
        sys_ = ctx.system
        return {
            "name": m.name,
            "description": str((m.metadata or {}).get("description", "")),
            "summary": m.summary(),
            "scene": ctx.scene.to_dict(),
            "inputs": [{"name": n, "unit": u} for n, u in zip(sys_.inputs, sys_.input_units,
                                                              strict=True)],
            "outputs": [{"name": n, "unit": u} for n, u in zip(sys_.outputs,
                                                               sys_.output_units, strict=True)],
            "parameters": self.base.parameters(),
            "changes": dict(self.changes),
        }

    def modes(self) -> dict[str, Any]:
        ctx = self.context
        modal = ctx.modal
        base = self._base_modal
        rows = []
        for m, mm in zip(modal.modes, ctx.mode_motions, strict=True):
            match, mac = _best_match(m.shape, base)
            rows.append({**mm, "kinetic_by_body": m.kinetic_by_body,
                         "kinetic_by_direction": m.kinetic_by_direction,
                         "base_number": match.number if match else None,
                         "base_f_n": match.natural_frequency_hz if match else None,
                         "mac": mac})
        return {"model": ctx.model.name, "modes": rows, "rigid_body_modes":
                modal.rigid_body_modes, "stable": modal.is_stable(),
                "changes": dict(self.changes)}

    def frf(self, input: str, output: str) -> dict[str, Any]:
        ctx = self.context
        sys_ = ctx.system
        if input not in sys_.inputs:
            raise LabelError(f"unknown input '{input}'; expected one of "
                             + (", ".join(sys_.inputs) or "(the model has no inputs)"))
        if output not in sys_.outputs:
            raise LabelError(f"unknown output '{output}'; expected one of "
                             + (", ".join(sys_.outputs) or "(the model has no outputs)"))
        f = ctx.frequency
        h = frf_matrix(sys_, f, [input], [output])[0, 0]
        unit_in = sys_.input_units[sys_.inputs.index(input)]
        unit_out = sys_.output_units[sys_.outputs.index(output)]
        peaks = [(n, s, ctx.modal.mode(n).label, ctx.modal.mode(n).natural_frequency_hz)
                 for n, s in peak_modes(ctx.modal, input, output)]
        return {"input": input, "output": output, "frequency": f.tolist(),
                "magnitude": np.abs(h).tolist(),
                "phase_deg": np.degrees(np.unwrap(np.angle(h))).tolist(),
                "units": f"{unit_out}/{unit_in}",
                "modes": [[m.number, m.natural_frequency_hz, m.label]
                          for m in ctx.modal.modes],
                "peaks": peaks}

    def apply(self, payload: dict[str, Any]) -> dict[str, Any]:
        """Apply ``{"set": {...}}`` and/or ``{"reset": true}``; returns modes and schematic."""
        if not isinstance(payload, dict):
            raise InputError("expected a JSON object such as {\"set\": {\"PATH\": VALUE}}")
        changes = {} if payload.get("reset") else dict(self.changes)
        new = payload.get("set", {})
        if not isinstance(new, dict):
            raise InputError("'set' must map parameter paths to numbers")
        valid = parameter_paths(self.base)  # every path of railrig.model.paths, sections too
        for path, value in new.items():
            if path not in valid:
                close = [p for p in valid if path.split(".")[-1] in p][:5]
                raise LabelError(f"unknown parameter '{path}'"
                                 + (f"; similar: {', '.join(close)}" if close else ""))
            try:
                v = float(value)
            except (TypeError, ValueError) as err:
                raise InputError(f"parameter '{path}': value {value!r} is not a number") \
                    from err
            if not math.isfinite(v):
                raise InputError(f"parameter '{path}': value must be finite")
            changes[path] = v
        model = self.base.with_parameters(changes) if changes else self.base
        ctx = self._context(model)
        with self._lock:
            self._ctx = ctx
            self.changes = changes
        return {**self.modes(), "scene": ctx.scene.to_dict()}


MAC_MATCH = 0.8
"""Smallest modal assurance criterion for a changed mode to be compared with an unchanged one
(0.8: the usual "same mode" threshold in correlation practice, Allemang 2003, Sound and
Vibration 37(8):14-23)."""


def _best_match(shape: np.ndarray, base) -> tuple[Any, float]:
    """The unchanged model's mode most like ``shape`` by the modal assurance criterion
    ``MAC = |φ_aᴴφ_b|² / (‖φ_a‖² ‖φ_b‖²)``, and its MAC; ``(None, mac)`` below
    :data:`MAC_MATCH` or when the DOFs differ."""
    best, best_mac = None, 0.0
    na = float(np.vdot(shape, shape).real)
    for b in base.modes:
        if b.shape.shape != shape.shape or na == 0:
            continue
        nb = float(np.vdot(b.shape, b.shape).real)
        mac = abs(np.vdot(b.shape, shape)) ** 2 / (na * nb) if nb > 0 else 0.0
        if mac > best_mac:
            best, best_mac = b, float(mac)
    return (best if best_mac >= MAC_MATCH else None), best_mac


class _Handler(BaseHTTPRequestHandler):
    server_version = "railrig-viewer"
    state: ViewerState  # set on the subclass made by serve()

    def log_message(self, format: str, *args: Any) -> None:  # quiet by default
        return

    def _send(self, status: int, body: bytes, ctype: str) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()
        self.wfile.write(body)

    def _json(self, status: int, value: Any) -> None:
        from ..io.jsonable import to_json

        self._send(status, to_json(value).encode("utf-8"), "application/json")

    def _error(self, status: int, message: str) -> None:
        self._json(status, {"error": message})

    def do_GET(self) -> None:  # noqa: N802 (http.server naming)
        url = urlparse(self.path)
        try:
            if url.path in STATIC:
                name, ctype = STATIC[url.path]
                self._send(HTTPStatus.OK, _static(name), ctype)
            elif url.path == "/static/plotly.min.js":
                self._send(HTTPStatus.OK, _plotly(), "text/javascript; charset=utf-8")
            elif url.path == "/favicon.ico":
                self.send_response(HTTPStatus.NO_CONTENT)
                self.end_headers()
            elif url.path == "/api/model":
                self._json(HTTPStatus.OK, self.state.model_info())
            elif url.path == "/api/modes":
                self._json(HTTPStatus.OK, self.state.modes())
            elif url.path == "/api/frf":
                q = parse_qs(url.query)
                if "input" not in q or "output" not in q:
                    self._error(HTTPStatus.BAD_REQUEST, "expected ?input=NAME&output=NAME")
                    return
                self._json(HTTPStatus.OK, self.state.frf(q["input"][0], q["output"][0]))
            else:
                self._error(HTTPStatus.NOT_FOUND, f"no such resource: {url.path}")
        except (InputError, LabelError, ModelError) as err:
            self._error(HTTPStatus.BAD_REQUEST, str(err).strip("'\""))
        except AnalysisError as err:
            self._error(HTTPStatus.UNPROCESSABLE_ENTITY, str(err))

    def do_POST(self) -> None:  # noqa: N802
        url = urlparse(self.path)
        if url.path != "/api/parameters":
            self._error(HTTPStatus.NOT_FOUND, f"no such resource: {url.path}")
            return
        try:
            length = int(self.headers.get("Content-Length", "0"))
        except ValueError:
            length = -1
        if not 0 < length <= MAX_BODY:
            self._error(HTTPStatus.BAD_REQUEST, f"expected a JSON body of 1 … {MAX_BODY} bytes")
            return
        try:
            payload = json.loads(self.rfile.read(length))
        except (ValueError, UnicodeDecodeError):
            self._error(HTTPStatus.BAD_REQUEST, "the body is not valid JSON")
            return
        try:
            self._json(HTTPStatus.OK, self.state.apply(payload))
        except (InputError, LabelError, ModelError) as err:
            self._error(HTTPStatus.BAD_REQUEST, str(err).strip("'\""))
        except AnalysisError as err:
            self._error(HTTPStatus.UNPROCESSABLE_ENTITY, str(err))


def serve(model: Model, host: str = "127.0.0.1", port: int = 8050,
          speed: float | None = None) -> ThreadingHTTPServer:
    """A viewer server for ``model`` bound to ``host:port`` (not yet serving).

    Call ``serve_forever()`` on the result (``port=0`` picks a free port: read it from
    ``server.server_address``).  Raises :class:`OSError` when the address is taken.
    """
    state = ViewerState(model, speed)
    handler = type("ViewerHandler", (_Handler,), {"state": state})
    server = ThreadingHTTPServer((host, port), handler)
    server.daemon_threads = True
    server.state = state  # type: ignore[attr-defined]
    return server


def start_in_thread(model: Model, host: str = "127.0.0.1", port: int = 0,
                    speed: float | None = None) -> tuple[ThreadingHTTPServer, threading.Thread]:
    """Start a viewer in a background thread; returns the server (``.shutdown()`` stops it)
    and the thread."""
    server = serve(model, host, port, speed)
    thread = threading.Thread(target=server.serve_forever, name="railrig-viewer", daemon=True)
    thread.start()
    return server, thread
