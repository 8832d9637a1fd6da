"""What a report is given besides the model, read from files: a recording.

Each reader accepts the object itself or a path, and raises :class:`~railrig.errors.InputError`
naming the option and the file when the file is missing or unreadable.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError

__all__ = ["read_recording_input"]


def read_recording_input(source):
    """A recording (:mod:`railrig.identification.recordings` layout) from an
    :class:`xarray.Dataset` or a file path (netCDF or CSV)."""
    import xarray as xr

    from ..identification.spectral import read_recording

    if isinstance(source, xr.Dataset):
        return source
    p = Path(source)
    if not p.exists():
        raise InputError(f"--recording {source}: no such file")
    return read_recording(p)

