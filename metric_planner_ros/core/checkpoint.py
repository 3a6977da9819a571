"""Checkpoints: ``{config, state_dict, meta}``, loaded without unpickling arbitrary objects.

Saved with ``torch.save`` and read back with ``torch.load(weights_only=True)``, which only
rebuilds tensors and plain containers; a payload that would run code is refused. ``meta``
carries a SHA-256 over the tensors and the config, checked on load.
"""
from __future__ import annotations

import hashlib
import json
import pickle
from pathlib import Path
from typing import Any

import torch

from .model import MetricNet, ModelConfig

SHIPPED = Path(__file__).resolve().parent.parent / "weights" / "default.pt"


class CheckpointError(RuntimeError):
    """A checkpoint could not be loaded; the message says which file and why."""


def state_checksum(config: dict, state_dict: dict[str, torch.Tensor]) -> str:
    """SHA-256 over the config (canonical JSON) and every tensor's name, dtype, shape and bytes."""
    h = hashlib.sha256(json.dumps(config, sort_keys=True).encode())
    for name in sorted(state_dict):
        t = state_dict[name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}".encode())
        h.update(t.numpy().tobytes() if t.dtype != torch.bool else t.to(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def save_checkpoint(model: MetricNet, path: str | Path, meta: dict[str, Any] | None = None) -> Path:
    """Write ``{config, state_dict, meta}`` (meta gets the checksum)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    config = model.cfg.to_dict()
    state = {k: v.detach().cpu().float() if v.is_floating_point() else v.detach().cpu()
             for k, v in model.state_dict().items()}
    meta = dict(meta or {})
    meta["sha256"] = state_checksum(config, state)
    torch.save({"config": config, "state_dict": state, "meta": meta}, path)
    return path


def load_checkpoint(path: str | Path) -> tuple[MetricNet, dict[str, Any]]:
    """Rebuild the model a checkpoint describes; CheckpointError names what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path}: file not found")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        raise CheckpointError(f"checkpoint {path}: refused, it holds objects other than tensors and "
                              f"plain containers (weights_only load): {str(e).splitlines()[0]}") from None
    except Exception as e:  # truncated / not a torch file
        raise CheckpointError(f"checkpoint {path}: unreadable ({type(e).__name__}: {e})") from None
    if not isinstance(blob, dict) or set(blob) != {"config", "state_dict", "meta"}:
        keys = sorted(blob) if isinstance(blob, dict) else type(blob).__name__
        raise CheckpointError(f"checkpoint {path}: expected keys config, state_dict, meta; got {keys}")
    config, state, meta = blob["config"], blob["state_dict"], blob["meta"]
    try:
        cfg = ModelConfig.from_dict(config)
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"checkpoint {path}: bad config: {e}") from None
    expected = meta.get("sha256") if isinstance(meta, dict) else None
    actual = state_checksum(config, state)
    if expected != actual:
        raise CheckpointError(f"checkpoint {path}: checksum mismatch (stored {expected}, computed {actual}): "
                              "the weights or config were modified after saving")
    model = MetricNet(cfg)
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    extra = sorted(set(state) - set(own))
    shapes = [f"{k}: checkpoint {tuple(state[k].shape)} vs model {tuple(own[k].shape)}"
              for k in set(own) & set(state) if tuple(own[k].shape) != tuple(state[k].shape)]
    if missing or extra or shapes:
        raise CheckpointError(f"checkpoint {path}: does not match its config: missing {missing}, "
                              f"unexpected {extra}, shape mismatches {sorted(shapes)}")
    model.load_state_dict(state)
    model.eval()
    return model, meta
