"""Outputs in the caller's framework: the extension returns NumPy arrays that own their memory; where the caller
passed PyTorch tensors they come back as tensors over the same memory (torch.from_dlpack, no copy)."""
from __future__ import annotations

import sys
from typing import Any


def is_torch(x: Any) -> bool:
    """True for a torch.Tensor (without importing torch when the caller never did)."""
    torch = sys.modules.get("torch")
    return torch is not None and isinstance(x, torch.Tensor)


def like(out: Any, *inputs: Any) -> Any:
    """out (a NumPy array, or a list of them) as torch tensors when any of inputs is one, else unchanged."""
    torch = sys.modules.get("torch")
    if torch is None:
        return out
    for x in inputs:
        if isinstance(x, torch.Tensor):
            break
    else:
        return out

    def wrap(o: Any) -> Any:  # the CUDA path's outputs are torch tensors already
        return o if isinstance(o, torch.Tensor) else torch.from_dlpack(o)

    if isinstance(out, list):
        return [wrap(o) for o in out]
    return wrap(out)
