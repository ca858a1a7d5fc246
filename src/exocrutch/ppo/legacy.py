"""One-time conversion of version-1 (``torch.save`` pickle) policy and checkpoint files to the safe format.

A pickle can carry code that runs when it is loaded, so the loaders refuse version-1 files (:mod:`.files`).  This
module, behind ``exocrutch convert``, is the one place that reads them -- with torch's restricted unpickler
(``torch.load(weights_only=True)``), which rebuilds tensors and plain data and, allowed explicitly here, numpy
arrays; any other object in the file is refused before anything of it runs.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import torch

from .config import CheckpointError
from .files import CHECKPOINT_FORMAT, POLICY_FORMAT, is_pickle, load_tree, save_tree
from .policy import POLICY_FILE, Policy, load_policy

#: numpy's array and scalar reconstruction and its numeric dtypes (what version-1 files hold besides tensors and plain
#: data; no object dtype); the numpy 1.x names are mapped to the same functions
_NUMPY_GLOBALS = [np._core.multiarray._reconstruct, np.ndarray, np.dtype, np._core.multiarray.scalar,
                  (np._core.multiarray._reconstruct, "numpy.core.multiarray._reconstruct"),
                  (np._core.multiarray.scalar, "numpy.core.multiarray.scalar")] + \
    [type(np.dtype(t)) for t in (np.bool_, np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16, np.uint32,
                                 np.uint64, np.float16, np.float32, np.float64)]
#: torch releases whose weights_only unpickler has no known way around it (CVE-2025-32434 affects <= 2.5.1)
MIN_TORCH = (2, 6)


def read_v1(path: Path) -> dict:
    """A version-1 file's dict, read without running anything it may carry; one-line CheckpointError if not."""
    version = tuple(int(p) for p in torch.__version__.split("+")[0].split(".")[:2])
    if version < MIN_TORCH:
        raise CheckpointError(f"converting needs torch >= {'.'.join(map(str, MIN_TORCH))} (a safe restricted "
                              f"unpickler); this is torch {torch.__version__}")
    try:
        with torch.serialization.safe_globals(_NUMPY_GLOBALS):
            data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - UnpicklingError (refused object), EOFError/RuntimeError (truncated)
        if isinstance(e, pickle.UnpicklingError) and "weights_only" in str(e).lower():
            why = next((ln.strip() for ln in str(e).splitlines() if "GLOBAL" in ln or "but got" in ln), "")
            raise CheckpointError(f"cannot convert {path}: it holds objects other than tensors, arrays and plain "
                                  f"data, so it was not loaded ({why[:160]})") from None
        raise CheckpointError(f"cannot convert {path}: truncated or not a torch file ({type(e).__name__})") from None
    if not isinstance(data, dict) or data.get("format") not in (POLICY_FORMAT, CHECKPOINT_FORMAT) \
            or data.get("version") != 1:
        raise CheckpointError(f"cannot convert {path}: not a version-1 exocrutch policy or checkpoint")
    return data


def _checkpoint_tree(d: dict) -> dict:
    from .learner import pack_state
    from .trainer import checkpoint_tree

    learner = pack_state(d["params"], d["optimizer"], d["obs_norm"], d["reward_scaler"], d["rng"])
    return checkpoint_tree(d["iteration"], d["global_step"], d["config"], d["net_spec"], d["reward_terms"], learner)


def convert_file(path: str | Path) -> bool:
    """Rewrite a version-1 policy or checkpoint file in the safe format, in place (atomically); False if it is
    in the safe format already.  The converted file is read back and compared with the original's tensors."""
    from .networks import NetSpec

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"file not found: {path}")
    with path.open("rb") as f:
        if not is_pickle(f.read(9)):
            return False
    d = read_v1(path)
    try:
        if d["format"] == POLICY_FORMAT:
            Policy(NetSpec.from_dict(d["net_spec"]), d["params"], d["obs_norm"], d["action_low"], d["action_high"],
                   d.get("meta")).save(path)
            back = load_policy(path).params
        else:
            save_tree(path, CHECKPOINT_FORMAT, _checkpoint_tree(d))
            back = torch.from_numpy(load_tree(path, CHECKPOINT_FORMAT)["learner"]["params"])
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise CheckpointError(f"cannot convert {path}: malformed version-1 file ({type(e).__name__}: {e})") from None
    if not torch.equal(back, d["params"].to(torch.float32)):  # pragma: no cover - a bug, not bad input
        raise CheckpointError(f"converting {path} changed its parameters")
    return True


def files_to_convert(path: str | Path) -> list[Path]:
    """``path`` itself, or a run folder's policy.pt and checkpoints."""
    path = Path(path)
    if not path.is_dir():
        return [path]
    found = [p for p in [path / POLICY_FILE] if p.is_file()] + sorted((path / "checkpoints").glob("ckpt_*.pt"))
    if not found:
        raise CheckpointError(f"{path}: no {POLICY_FILE} or checkpoints/ckpt_*.pt to convert")
    return found
