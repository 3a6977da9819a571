"""Checkpoints: ``{config, state_dict, meta}``, loaded without unpickling arbitrary objects.

Saved with ``torch.save`` and read back with ``torch.load(weights_only=True)``, which only
rebuilds tensors and plain containers; a payload that would run code is refused. ``meta``
carries a SHA-256 over the tensors and the config, checked on load, and one SHA-256 per config
key and per tensor (``sha256_parts``) so that a mismatch names what differs.

Loading an untrusted file is bounded: files over ``MAX_BYTES`` are refused unread, the structure
and the config's types are checked before anything is built, the model is first built on the
``meta`` device (no memory) to compare every tensor's shape, and non-finite weights are refused.
The checksum detects corruption and edits; it is not a signature (whoever can rewrite the file
can rewrite the checksum), which is why the code-execution safety comes from ``weights_only``.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import pickle
from pathlib import Path
from typing import Any

import torch

from .model import MetricNet, ModelConfig

SHIPPED = Path(__file__).resolve().parents[2] / "weights" / "default.pt"
MAX_BYTES = 256 << 20     # checkpoints larger than this are refused unread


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


def part_checksums(config: dict, state_dict: dict[str, torch.Tensor]) -> dict[str, str]:
    """One SHA-256 per config key (``config.<key>``) and per tensor (``state_dict.<name>``)."""
    parts = {f"config.{k}": hashlib.sha256(json.dumps(v, sort_keys=True).encode()).hexdigest()
             for k, v in config.items()}
    for name, t in state_dict.items():
        parts[f"state_dict.{name}"] = state_checksum({}, {name: t})
    return parts


def _describe_mismatch(stored_parts: Any, config: dict, state: dict) -> str:
    """Which config keys / tensors differ from the saved ones (when the file recorded them)."""
    if not isinstance(stored_parts, dict):
        return "the file records no per-part checksums, so what changed cannot be named"
    now = part_checksums(config, state)
    changed = sorted(k for k in set(now) & set(stored_parts) if now[k] != stored_parts[k])
    added = sorted(set(now) - set(stored_parts))
    removed = sorted(set(stored_parts) - set(now))
    bits = [f"{label}: {', '.join(names[:8])}{' ...' if len(names) > 8 else ''}"
            for label, names in (("changed", changed), ("added", added), ("removed", removed)) if names]
    return "; ".join(bits) if bits else "every part matches its own checksum, so the stored total was edited"


def save_checkpoint(model: MetricNet, path: str | Path, meta: dict[str, Any] | None = None) -> Path:
    """Write ``{config, state_dict, meta}`` (meta gets the checksum and the per-part checksums)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    config = model.cfg.to_dict()
    state = {k: v.detach().cpu().float() if v.is_floating_point() else v.detach().cpu()
             for k, v in model.state_dict().items()}
    meta = dict(meta or {})
    meta["sha256"] = state_checksum(config, state)
    meta["sha256_parts"] = part_checksums(config, state)
    torch.save({"config": config, "state_dict": state, "meta": meta}, path)
    return path


def _config_problems(config: dict) -> list[str]:
    """Type checks of a checkpoint's config against ModelConfig's fields (before anything is built)."""
    out = []
    for f in dataclasses.fields(ModelConfig):
        if f.name not in config:
            continue
        v, want = config[f.name], type(f.default)
        if want is bool:
            ok = isinstance(v, bool)
        elif want is int:
            ok = isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 1 << 20
        elif want is float:
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        else:
            ok = isinstance(v, want)
        if not ok:
            out.append(f"{f.name}={v!r:.60} (expected {want.__name__}"
                       f"{' in [0, 2^20]' if want is int else ', finite' if want is float else ''})")
    return out


def load_checkpoint(path: str | Path) -> tuple[MetricNet, dict[str, Any]]:
    """Rebuild the model a checkpoint describes; CheckpointError names what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path}: file not found" if not path.exists()
                              else f"checkpoint {path}: not a regular file")
    size = path.stat().st_size
    if size > MAX_BYTES:
        raise CheckpointError(f"checkpoint {path}: {size} bytes, over the {MAX_BYTES}-byte limit; refused unread")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        first = (str(e).splitlines() or [type(e).__name__])[0][:300]
        raise CheckpointError(f"checkpoint {path}: refused by the weights-only loader (not only tensors and plain "
                              f"containers; nothing in it was executed): {first}") from None
    except Exception as e:  # truncated / not a torch file
        raise CheckpointError(f"checkpoint {path}: unreadable ({type(e).__name__}: "
                              f"{' '.join(str(e).split())[:300]})") from None
    if not isinstance(blob, dict) or set(blob) != {"config", "state_dict", "meta"}:
        keys = sorted(map(str, blob)) if isinstance(blob, dict) else type(blob).__name__
        raise CheckpointError(f"checkpoint {path}: expected keys config, state_dict, meta; got {keys}")
    config, state, meta = blob["config"], blob["state_dict"], blob["meta"]
    if not isinstance(config, dict) or not all(isinstance(k, str) for k in config):
        raise CheckpointError(f"checkpoint {path}: bad config: expected a mapping of names, got {type(config).__name__}")
    if not isinstance(state, dict) or not all(isinstance(k, str) and isinstance(v, torch.Tensor)
                                              for k, v in state.items()):
        raise CheckpointError(f"checkpoint {path}: state_dict must map names to tensors")
    if not isinstance(meta, dict):
        raise CheckpointError(f"checkpoint {path}: meta must be a mapping, got {type(meta).__name__}")
    bad = _config_problems(config)
    if bad:
        raise CheckpointError(f"checkpoint {path}: bad config: {'; '.join(bad)}")
    try:
        cfg = ModelConfig.from_dict(config)
    except Exception as e:  # noqa: BLE001 - unknown keys, bad values
        raise CheckpointError(f"checkpoint {path}: bad config: {e}") from None
    expected = meta.get("sha256")
    try:
        actual = state_checksum(config, state)
    except Exception as e:  # noqa: BLE001 - config not JSON-able, odd tensors
        raise CheckpointError(f"checkpoint {path}: cannot checksum ({type(e).__name__}: {e})") from None
    if expected != actual:
        raise CheckpointError(f"checkpoint {path}: checksum mismatch (stored {expected!s:.64}, computed {actual}): "
                              f"the weights or config were modified after saving; "
                              f"{_describe_mismatch(meta.get('sha256_parts'), config, state)}")
    try:
        with torch.device("meta"):              # shapes only: a huge config allocates nothing
            own = {k: (tuple(v.shape), v.dtype) for k, v in MetricNet(cfg).state_dict().items()}
    except Exception as e:  # noqa: BLE001 - a config the model cannot be built from
        raise CheckpointError(f"checkpoint {path}: bad config: cannot build the model ({type(e).__name__}: {e})") from None
    missing = sorted(set(own) - set(state))
    extra = sorted(set(state) - set(own))
    shapes = [f"{k}: checkpoint {tuple(state[k].shape)} vs model {own[k][0]}"
              for k in set(own) & set(state) if tuple(state[k].shape) != own[k][0]]
    if missing or extra or shapes:
        raise CheckpointError(f"checkpoint {path}: does not match its config: missing {missing}, "
                              f"unexpected {extra}, shape mismatches {sorted(shapes)}")
    dtypes = sorted(f"{k}: {state[k].dtype} vs {own[k][1]}" for k in own
                    if state[k].is_floating_point() != own[k][1].is_floating_point
                    or (not own[k][1].is_floating_point and state[k].dtype != own[k][1]))
    if dtypes:
        raise CheckpointError(f"checkpoint {path}: tensor types do not match the model: {dtypes}")
    nonfinite = sorted(k for k, v in state.items() if v.is_floating_point() and not bool(torch.isfinite(v).all()))
    if nonfinite:
        raise CheckpointError(f"checkpoint {path}: non-finite weights in {nonfinite}")
    model = MetricNet(cfg)
    try:
        model.load_state_dict(state)
    except Exception as e:  # noqa: BLE001
        raise CheckpointError(f"checkpoint {path}: weights do not load ({type(e).__name__}: {e})") from None
    model.eval()
    return model, meta
