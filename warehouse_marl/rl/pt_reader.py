"""Reading a ``torch.save`` file of named tensors with numpy alone (no torch import).

A ``.pt`` file is a zip archive: ``<name>/data.pkl`` pickles the saved object, with each tensor as a call
of ``torch._utils._rebuild_tensor_v2`` on a *storage* that the pickle names by key (a persistent id), and
``<name>/data/<key>`` holds that storage's raw bytes (``<name>/byteorder``: their byte order).
:func:`read_pt_arrays` unpickles ``data.pkl`` with a restricted unpickler that builds every tensor as a numpy
array viewing its storage's bytes, and accepts only what a dict of tensors pickles to: the tensor rebuild
function, the typed storages of the dtypes below and ``collections.OrderedDict``. Anything else (a module,
an optimiser, a custom class) is refused with a ``ValueError`` naming the file and the object, before it is
built: no code from the file runs.

The arrays equal ``torch.load(path, weights_only=True)``'s tensors' ``.numpy()``, value for value and dtype for
dtype.
"""

from __future__ import annotations

import collections
import io
import os
import pickle
import zipfile
from pathlib import Path

import numpy as np

__all__ = ["STORAGE_DTYPES", "read_pt_arrays"]

STORAGE_DTYPES = {
    "FloatStorage": np.float32, "DoubleStorage": np.float64, "HalfStorage": np.float16,
    "LongStorage": np.int64, "IntStorage": np.int32, "ShortStorage": np.int16, "CharStorage": np.int8,
    "ByteStorage": np.uint8, "BoolStorage": np.bool_,
}
"""The typed storages read, by torch's class name, and their numpy dtypes (torch's other dtypes are refused)."""


class _StorageType:
    """What the pickle's ``torch.<Name>Storage`` global stands for: a dtype."""

    def __init__(self, name: str):
        self.name, self.dtype = name, np.dtype(STORAGE_DTYPES[name])


class _Refused(Exception):
    """The file holds something the reader does not build (the message says what)."""


class _Corrupt(Exception):
    """The file is not a whole ``torch.save`` archive (the message says what is wrong)."""


def _is_count(value) -> bool:
    """An ``int`` (not a ``bool``) >= 0."""
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


class _Unpickler(pickle.Unpickler):
    """Unpickles ``data.pkl`` with the globals of a dict of tensors only; tensors become numpy arrays."""

    def __init__(self, data: bytes, read_storage):
        super().__init__(io.BytesIO(data))
        self._read_storage = read_storage
        self._storages: dict[str, np.ndarray] = {}

    def find_class(self, module: str, name: str):
        if (module, name) == ("torch._utils", "_rebuild_tensor_v2"):
            return self._rebuild_tensor
        if (module, name) == ("collections", "OrderedDict"):
            return collections.OrderedDict
        if module == "torch" and name in STORAGE_DTYPES:
            return _StorageType(name)
        raise _Refused(f"{module}.{name}")

    def persistent_load(self, pid):
        if not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] == "storage"):
            raise _Refused(f"a persistent id {pid!r:.60}")
        kind, key, _location, numel = pid[1:]
        if not isinstance(kind, _StorageType):
            raise _Refused(f"a storage of type {kind!r:.60}")
        if not isinstance(key, str) or not _is_count(numel):
            raise _Refused(f"a storage {key!r:.40} of {numel!r:.20} elements")
        if key not in self._storages:
            self._storages[key] = self._read_storage(key, kind.dtype, numel)
        return self._storages[key]

    @staticmethod
    def _rebuild_tensor(storage, offset, size, stride, requires_grad, hooks, metadata=None) -> np.ndarray:
        """The tensor as a numpy copy of its elements (``torch._utils._rebuild_tensor_v2``'s arguments)."""
        if not isinstance(storage, np.ndarray):
            raise _Refused("a tensor on something other than a storage")
        if metadata:
            raise _Refused("a tensor with Python metadata")
        size, stride = tuple(size), tuple(stride)
        if len(size) != len(stride) or not all(map(_is_count, (offset, *size, *stride))):
            raise _Refused(f"a tensor of size {size!r:.60} and stride {stride!r:.60} at {offset!r:.20}")
        if 0 not in size:
            last = offset + sum((n - 1) * s for n, s in zip(size, stride))
            if last >= len(storage):
                raise _Corrupt(f"a tensor reaching element {last} of a storage of {len(storage)}")
        elif offset > len(storage):
            raise _Corrupt(f"an empty tensor at element {offset} of a storage of {len(storage)}")
        item = storage.itemsize
        view = np.lib.stride_tricks.as_strided(storage[offset:], shape=size, strides=[s * item for s in stride])
        return np.array(view, dtype=storage.dtype.newbyteorder("="), copy=True)


def read_pt_arrays(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """A ``torch.save`` file's dict of named tensors, as numpy arrays, without importing torch.

    Args:
        path: The ``.pt`` file (torch's zip format, written by ``torch.save`` since torch 1.6).

    Returns:
        Tensor name to array (a copy, in the file's dtype, native byte order).

    Raises:
        ValueError: The file cannot be read, is not a ``torch.save`` zip (a text file, a truncated download),
            or holds anything but a non-empty dict of named tensors of the dtypes in
            :data:`STORAGE_DTYPES`; one line naming the file.
    """
    path = Path(path)
    try:
        archive = zipfile.ZipFile(path)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the weights file ({exc.strerror or exc})") from None
    except zipfile.BadZipFile as exc:
        raise ValueError(f"{path}: not a weights file written by torch.save (corrupt or truncated?): "
                         f"not a zip archive, torch.save's format since torch 1.6 ({exc})") from None
    with archive:
        pickles = [n for n in archive.namelist() if n.endswith("/data.pkl") and n.count("/") == 1]
        if len(pickles) != 1:
            raise ValueError(f"{path}: not a weights file written by torch.save (corrupt or truncated?): "
                             f"{len(pickles)} data.pkl records")
        prefix = pickles[0][: -len("data.pkl")]
        names = set(archive.namelist())
        order = "little"
        try:
            if prefix + "byteorder" in names:
                order = archive.read(prefix + "byteorder").decode("ascii", "replace")
            if order not in ("little", "big"):
                raise _Corrupt(f"unknown byte order {order!r:.20}")

            def read_storage(key: str, dtype: np.dtype, numel: int) -> np.ndarray:
                name = f"{prefix}data/{key}"
                if name not in names:
                    raise _Corrupt(f"no record {name!r}")
                raw = archive.read(name)
                if len(raw) != numel * dtype.itemsize:
                    raise _Corrupt(f"record {name!r} holds {len(raw)} bytes, not {numel} of {dtype}")
                return np.frombuffer(raw, dtype=dtype.newbyteorder("<" if order == "little" else ">"))

            state = _Unpickler(archive.read(pickles[0]), read_storage).load()
        except _Refused as exc:
            raise ValueError(f"{path}: holds {exc}, which the numpy reader does not build (it reads a dict of "
                             "tensors of numpy's dtypes only)") from None
        except _Corrupt as exc:
            raise ValueError(f"{path}: not a weights file written by torch.save (corrupt or truncated?): "
                             f"{exc}") from None
        except Exception as exc:  # zipfile's CRC and EOF errors, pickle's errors on a damaged data.pkl
            detail = " ".join(str(exc).split())[:160]
            raise ValueError(f"{path}: not a weights file written by torch.save (corrupt or truncated?): "
                             f"{type(exc).__name__}{': ' + detail if detail else ''}") from None
    if not (isinstance(state, dict) and state
            and all(isinstance(k, str) and isinstance(v, np.ndarray) for k, v in state.items())):
        raise ValueError(f"{path}: holds a {type(state).__name__}, not a state_dict of named tensors")
    return dict(state)
