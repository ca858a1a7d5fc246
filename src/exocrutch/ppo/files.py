"""Run-folder files: the one atomic write, and the policy / checkpoint file format, which holds no code.

A policy or checkpoint file is a `safetensors <https://huggingface.co/docs/safetensors>`_ file: every array
(weights, Adam moments, normaliser statistics, RNG keys) is a named tensor, and everything else (format tag,
config, counters, RNG integers) is one JSON document in the header's metadata.  Reading one parses JSON and copies
bytes, so nothing in the file can run -- unlike a pickle, which ``torch.load(weights_only=False)`` executes.

Files of the first, pickle-based format (``torch.save``) are refused with a line that names the conversion
command (``exocrutch convert``, :mod:`exocrutch.ppo.legacy`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .config import CheckpointError

POLICY_FORMAT = "exocrutch-ppo-policy"
CHECKPOINT_FORMAT = "exocrutch-ppo-checkpoint"
FORMAT_VERSION = 2  # 1: torch.save pickle (refused; exocrutch convert), 2: safetensors + JSON
_HEADER_KEY = "exocrutch"  # the safetensors metadata entry holding the JSON document
_TENSOR = "__tensor__"  # JSON placeholder {"__tensor__": name} for an array stored as a tensor
#: first bytes of torch.save's zip archive and of a raw pickle (protocol >= 2)
PICKLE_MAGIC = (b"PK\x03\x04", b"\x80")


def is_pickle(head: bytes) -> bool:
    """Whether a file's first 9 bytes are torch.save's (zip or raw pickle), not safetensors'. A safetensors
    file starts with its JSON header's length (8 bytes, little-endian) and then ``{``; a header 0x..80 bytes long
    also starts with 0x80, so the pickle opcode alone is not enough: it must be followed by a protocol number
    (2-5) and the ``{`` must be missing."""
    if head.startswith(PICKLE_MAGIC[0]):
        return True
    return head[:1] == b"\x80" and head[1:2] in (b"\x02", b"\x03", b"\x04", b"\x05") and head[8:9] != b"{"


def atomic_write(path: str | Path, data: bytes | str) -> Path:
    """Write ``data`` to ``path`` through a temporary file and ``os.replace``: a crash leaves the old file or the
    new one, never half of one."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data.encode() if isinstance(data, str) else data)
    os.replace(tmp, path)
    return path


def save_tree(path: str | Path, kind: str, tree: dict[str, Any]) -> Path:
    """Write a nested dict of plain JSON data and arrays (numpy or torch) as a ``kind`` file, atomically."""
    import safetensors.numpy

    tensors: dict[str, np.ndarray] = {}

    def encode(x: Any, name: str) -> Any:
        if isinstance(x, torch.Tensor):
            x = x.detach().cpu().numpy()
        if isinstance(x, np.ndarray):
            tensors[name] = np.ascontiguousarray(x)
            return {_TENSOR: name}
        if isinstance(x, dict):
            return {str(k): encode(v, f"{name}/{k}") for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [encode(v, f"{name}/{i}") for i, v in enumerate(x)]
        return x  # json.dumps rejects anything that is not plain data

    doc = {"format": kind, "version": FORMAT_VERSION, **encode(tree, "")}
    return atomic_write(path, safetensors.numpy.save(tensors, metadata={_HEADER_KEY: json.dumps(doc)}))


def load_tree(path: str | Path, kind: str) -> dict[str, Any]:
    """Read a ``kind`` file written by :func:`save_tree`; arrays come back as numpy arrays.

    Every failure is a one-line :class:`CheckpointError` naming the file: missing, old pickle format, truncated
    or corrupt, another kind, another version.
    """
    from safetensors import SafetensorError, safe_open

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"file not found: {path}")
    with path.open("rb") as f:
        head = f.read(9)
    if is_pickle(head):
        raise CheckpointError(f"{path} is in the old pickle-based format, which can run code when loaded: not "
                              f"loaded; if you trust where it came from, convert it once: exocrutch convert {path}")
    try:
        with safe_open(str(path), framework="numpy") as f:
            doc = json.loads((f.metadata() or {})[_HEADER_KEY])
            arrays = {name: np.array(f.get_tensor(name)) for name in f.keys()}  # copies: writable, file closed
    except (SafetensorError, OSError, KeyError, ValueError) as e:
        reason = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise CheckpointError(f"{path} is truncated or corrupt (not a readable exocrutch file: {reason})") from None
    if not isinstance(doc, dict) or doc.get("format") != kind:
        got = doc.get("format") if isinstance(doc, dict) else None
        raise CheckpointError(f"{path} is not an {kind} file" + (f" (it is an {got} file)" if got else ""))
    if doc.get("version") != FORMAT_VERSION:
        raise CheckpointError(f"{path} has format version {doc.get('version')!r}; this version of exocrutch reads "
                              f"{FORMAT_VERSION}")

    def decode(x: Any) -> Any:
        if isinstance(x, dict):
            if set(x) == {_TENSOR}:
                if x[_TENSOR] not in arrays:
                    raise CheckpointError(f"{path} is corrupt (tensor {x[_TENSOR]!r} missing)")
                return arrays[x[_TENSOR]]
            return {k: decode(v) for k, v in x.items()}
        if isinstance(x, list):
            return [decode(v) for v in x]
        return x

    return decode(doc)
