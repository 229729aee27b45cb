"""Reading ``.npy`` and ``.npz`` files that anyone may have written: bounded, never a pickle.

``numpy.load`` trusts the header: a 128-byte ``.npy`` whose header announces a 20000×100000
array makes it allocate 15 GiB before it notices that the data is missing, and every damaged file
surfaces as a different exception (``BadZipFile``, ``EOFError``, a ``ValueError`` that reads like
a pickle refusal). Here the header is parsed by NumPy's own format functions
(``numpy.lib.format``), then checked against the bytes that are really there *before* anything
is allocated, and every problem becomes one ``InvalidInputError`` that names the file and the
reason:

- not a ``.npy`` (magic bytes), or a damaged header;
- a dtype holding Python objects (loading it would unpickle) or not plain data (structured);
- truncated (the header announces more bytes than follow) or with bytes after the array;
- an ``.npz`` that is not a zip archive, is damaged (bad CRC, truncated member), holds no
  arrays, or a compressed member that would inflate beyond ``MAX_INFLATED_BYTES`` (a zip bomb).

An array backed by bytes on disk is read with exactly as many bytes as it needs; if the machine
cannot hold it, the ``MemoryError`` is reported as such.
"""

from __future__ import annotations

import io
import math
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import IO

import numpy as np

from .errors import InvalidInputError

__all__ = ["MAX_INFLATED_BYTES", "NpzArchive", "read_npy", "read_npy_bytes", "read_npz_bytes"]

MAGIC = b"\x93NUMPY"
# header lengths numpy itself accepts without allow_pickle (numpy.lib.format's default)
MAX_HEADER_BYTES = 10_000
# a compressed .npz member may claim at most this many bytes once inflated
MAX_INFLATED_BYTES = 1 << 31
# plain-data dtypes: booleans, integers, floats (cost matrices) and strings (names)
_PLAIN_KINDS = "biufUS"


def _size_text(n: int) -> str:
    for unit, scale in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} bytes"


def _header(fh: IO[bytes], label: str) -> tuple[tuple[int, ...], bool, np.dtype]:
    """The (shape, fortran_order, dtype) of the ``.npy`` stream at ``fh``, checked."""
    start = fh.read(len(MAGIC) + 2)
    if start[: len(MAGIC)] != MAGIC or len(start) < len(MAGIC) + 2:
        raise InvalidInputError(
            f"{label} is not a valid NumPy .npy file (it does not start with the .npy magic bytes)"
        )
    version = (start[-2], start[-1])
    try:
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(
                fh, max_header_size=MAX_HEADER_BYTES
            )
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(
                fh, max_header_size=MAX_HEADER_BYTES
            )
        elif version != (3, 0):
            raise ValueError(f"unknown .npy format version {version[0]}.{version[1]}")
        else:  # 3.0 exists only for structured dtypes with non-Latin-1 field names
            raise InvalidInputError(
                f"{label} uses .npy format version {version[0]}.{version[1]}, which only "
                "structured arrays need; expected a plain numeric array"
            )
    except InvalidInputError:
        raise
    except Exception as exc:  # numpy's header parser (tokenize, literal_eval) raises many kinds
        raise InvalidInputError(f"{label} has a damaged .npy header: {_one_line(exc)}") from exc
    if any(n < 0 for n in shape):
        raise InvalidInputError(f"{label} has a damaged .npy header: shape {shape}")
    if dtype.hasobject:
        raise InvalidInputError(
            f"{label} holds Python objects (dtype {dtype}); pickles are never loaded"
        )
    if dtype.kind not in _PLAIN_KINDS or dtype.fields is not None or dtype.subdtype is not None:
        raise InvalidInputError(
            f"{label}: expected an array of numbers (or of names), got dtype {dtype}"
        )
    return tuple(int(n) for n in shape), bool(fortran), dtype


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _read_array(fh: IO[bytes], size: int, label: str, *, backed: bool = True) -> np.ndarray:
    """The array of the ``.npy`` stream ``fh`` holding ``size`` bytes in all.

    ``backed``: the bytes exist (a file, a stored zip member); otherwise (a compressed member)
    the announced size is capped at ``MAX_INFLATED_BYTES``.
    """
    shape, fortran, dtype = _header(fh, label)
    count = math.prod(shape)
    needed = count * dtype.itemsize
    available = size - fh.tell()
    described = f"shape {shape} of {dtype} ({_size_text(needed)})"
    if needed > available:
        raise InvalidInputError(
            f"{label} is truncated: its header announces {described}, but only "
            f"{_size_text(max(available, 0))} of data follow"
        )
    if needed < available:
        raise InvalidInputError(
            f"{label} has {_size_text(available - needed)} after its array of {described} "
            "(not a file numpy wrote)"
        )
    if not backed and needed > MAX_INFLATED_BYTES:
        raise InvalidInputError(
            f"{label} is a compressed member that would inflate to {_size_text(needed)}, more "
            f"than the {_size_text(MAX_INFLATED_BYTES)} accepted from a compressed archive; "
            "save it uncompressed (numpy.savez or .npy)"
        )
    try:
        flat = np.empty(count, dtype=dtype)
    except (MemoryError, ValueError) as exc:
        raise InvalidInputError(
            f"{label}: {described} does not fit in this machine's memory"
        ) from exc
    if needed:
        view = memoryview(flat.view(np.uint8))
        done = 0
        while done < needed:
            got = fh.readinto(view[done:])
            if not got:
                raise InvalidInputError(
                    f"{label} is truncated: {_size_text(done)} of {_size_text(needed)} read"
                )
            done += got
    if dtype.kind == "U" and flat.size and dtype.itemsize:
        codes = flat.view(dtype.byteorder.replace("|", "=") + "u4")
        if codes.max() > 0x10FFFF:  # numpy would crash turning these into Python strings
            raise InvalidInputError(f"{label} holds text that is not Unicode (dtype {dtype})")
    return flat.reshape(shape, order="F" if fortran else "C")


def read_npy(path: str | Path, label: str) -> np.ndarray:
    """The array in the ``.npy`` file ``path``; ``label`` (e.g. ``"costs file 'c.npy'"``)
    names it in messages."""
    with open(path, "rb") as fh:
        size = fh.seek(0, io.SEEK_END)
        fh.seek(0)
        return _read_array(fh, size, label)


def read_npy_bytes(data: bytes, label: str) -> np.ndarray:
    """``read_npy`` of bytes in memory."""
    return _read_array(io.BytesIO(data), len(data), label)


# zipfile/zlib raise these for damaged, encrypted or exotic archives
_ZIP_ERRORS = (
    zipfile.BadZipFile,
    zipfile.LargeZipFile,
    zlib.error,
    EOFError,
    NotImplementedError,
    RuntimeError,
    OSError,
    ValueError,
)


class NpzArchive:
    """The arrays of an ``.npz`` (zip) archive, read one by one on request.

    ``names`` are the array names (member names without ``.npy``); members that are not
    ``.npy`` files are ignored, as ``numpy.savez`` never writes any.
    """

    def __init__(self, source: str | Path | IO[bytes], label: str) -> None:
        self.label = label
        try:
            self._zip = zipfile.ZipFile(source)
        except _ZIP_ERRORS as exc:
            raise InvalidInputError(
                f"{label} is not a valid .npz (zip) archive: {_one_line(exc)}"
            ) from exc
        members: dict[str, zipfile.ZipInfo] = {}
        for info in self._zip.infolist():
            if info.is_dir() or not info.filename.endswith(".npy"):
                continue
            name = info.filename[: -len(".npy")]
            if name in members:
                self._zip.close()
                raise InvalidInputError(f"{label} holds two arrays named {name!r}")
            members[name] = info
        self._members: Mapping[str, zipfile.ZipInfo] = members

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._members)

    def __contains__(self, name: object) -> bool:
        return name in self._members

    def read(self, name: str) -> np.ndarray:
        """The array ``name``; damaged members raise ``InvalidInputError``."""
        info = self._members[name]
        label = f"array {name!r} of {self.label}"
        try:
            with self._zip.open(info) as fh:
                return _read_array(
                    fh, info.file_size, label, backed=info.compress_type == zipfile.ZIP_STORED
                )
        except InvalidInputError:
            raise
        except _ZIP_ERRORS as exc:
            raise InvalidInputError(f"{label} is damaged: {_one_line(exc)}") from exc

    def close(self) -> None:
        self._zip.close()

    def __enter__(self) -> NpzArchive:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_npz_bytes(data: bytes, label: str) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` archive held in memory."""
    with NpzArchive(io.BytesIO(data), label) as archive:
        return {name: archive.read(name) for name in archive.names}
