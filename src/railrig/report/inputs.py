"""What a report is given besides the model, read from files: a recording, a diagnosis
evaluation.

Each reader accepts the object itself or a path, and raises :class:`~railrig.errors.InputError`
naming the option and the file when the file is missing or unreadable.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError

__all__ = ["read_recording_input", "read_evaluation_input"]


def read_recording_input(source):
    """A recording (:mod:`railrig.identification.recordings` layout) from an
    :class:`xarray.Dataset` or a file path (netCDF or CSV)."""
    import xarray as xr

    from ..identification.recordings import read_recording

    if isinstance(source, xr.Dataset):
        return source
    p = Path(source)
    if not p.exists():
        raise InputError(f"--recording {source}: no such file")
    return read_recording(p)



def read_evaluation_input(source):
    """A diagnosis evaluation (:class:`railrig.diagnosis.protocol.ProtocolResult`) from the
    result itself, its :meth:`~railrig.diagnosis.protocol.ProtocolResult.to_dict` or a JSON
    file written by ``railrig evaluate ... -o FILE.json``."""
    import json
    from collections.abc import Mapping

    from ..diagnosis.protocol import ProtocolResult

    if isinstance(source, ProtocolResult):
        return source
    if isinstance(source, Mapping):
        return ProtocolResult.from_dict(source)
    p = Path(source)
    if not p.exists():
        raise InputError(f"--evaluation {source}: no such file")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except UnicodeDecodeError as err:
        raise InputError(f"--evaluation {source}: not a text file ({err.reason}); expected the "
                         "JSON 'railrig evaluate ... -o FILE.json' writes") from err
    except json.JSONDecodeError as err:
        raise InputError(f"--evaluation {source}: line {err.lineno} column {err.colno}: not "
                         f"JSON ({err.msg}); expected the file 'railrig evaluate ... -o "
                         "FILE.json' writes") from err
    return ProtocolResult.from_dict(data, source=f"--evaluation {source}")
