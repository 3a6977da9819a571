"""The metric generator of Algorithm 1: Encoder -> Router -> Composer, G(s) = exp(sum H_i(s)).

Every keypoint (each obstacle and the goal) is encoded independently in its own learned Sim(2)
frame, the Router turns each embedding into a full 9-slot parameter set, and the Composer sums
all slot contributions of all keypoints in sym(2) before one exponential. Because the sum runs
over keypoints, permuting obstacles cannot change G, and any number of obstacles (also zero) works.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import torch
from torch import nn
from torch.nn import functional as F

from . import features
from .features import FEAT_DIM, FEATURE_KINDS, goal_scale
from .lie import bound_sym, expsym

N_GENERATORS = 3
DIR_BASES = ("goal", "normal", "tangent")
KERNEL_SOURCES = ("goal", "obstacle")
AMP_LOG_MAX = 40.0     # amplitude="exp": ln(amplitude) = AMP_LOG_MAX tanh(raw / AMP_SOFTNESS)
AMP_SOFTNESS = 4.0
GOAL_RANGE_MAX = 4.0   # goal="local": the goal kernel's range is GOAL_RANGE_MAX sigmoid(raw) (x median radius)
GOAL_REACH = 4.0       # goal="local": the goal keypoint's terms are windowed to GOAL_REACH median radii


def strict_from_dict(cls, d: dict, what: str):
    """Build dataclass ``cls`` from a mapping, refusing keys it does not know (config files, checkpoints)."""
    unknown = set(d) - {f.name for f in fields(cls)}
    if unknown:
        raise ValueError(f"unknown {what} config keys: {sorted(unknown)}")
    return cls(**d)


@dataclass
class ModelConfig:
    """Everything needed to rebuild a model; saved beside the weights in every checkpoint."""

    n_instances: int = 3          # slots = 3 generators x n_instances
    enc_hidden: int = 128         # Encoder MLP 128 -> 128 -> 16
    embed_dim: int = 16
    router_hidden: int = 64       # Router body 16 -> 64 -> 64
    frame_hidden: int = 32        # RefParamHead hidden width
    h_max: float = 20.0           # bound on |eigenvalues of H| (see lie.bound_sym)
    eps: float = 1e-3             # softplus + eps for amplitude, decay, range
    frame_heads: bool = True      # ablation: False freezes dtheta = 0, ds = 1
    gating: str = "dense"         # "dense" sigmoid gates or "topk" hard top-k selection
    top_k: int = 6
    # issue 10's levers (the defaults are the paper's model; docs/DESIGN.md "Invariant model")
    features: str = "absolute"    # keypoint features (metric.features): "absolute" (paper) or "local" (invariant)
    goal: str = "absolute"        # "absolute" (paper) or "local": obstacles ignore the goal, the goal kernel's
                                  # reach is bounded, in units of the median obstacle radius
    amplitude: str = "softplus"   # "softplus" (paper) or "exp": log-amplitude, for barriers up to h_max

    def __post_init__(self):
        for name, allowed in (("features", FEATURE_KINDS), ("goal", ("absolute", "local")),
                              ("amplitude", ("softplus", "exp")), ("gating", ("dense", "topk"))):
            if getattr(self, name) not in allowed:
                raise ValueError(f"model config {name}={getattr(self, name)!r}: must be one of {allowed}")

    @property
    def n_slots(self) -> int:
        return N_GENERATORS * self.n_instances

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ModelConfig":
        return strict_from_dict(cls, d, "model")


def keypoint_features(obstacles: torch.Tensor, goal: torch.Tensor, kind: str = "absolute") -> torch.Tensor:
    """``metric.features.keypoint_features`` as a tensor of the goal's dtype (features carry no gradient)."""
    f = features.keypoint_features(obstacles.detach().cpu().double().numpy(), goal.detach().cpu().double().numpy(),
                                   kind)
    return torch.as_tensor(f, dtype=goal.dtype)


def sim2_transform(f: torch.Tensor, frame: torch.Tensor) -> torch.Tensor:
    """Sim2Trans of Alg. 1: apply (tx, ty, log-scale, theta) to the geometric features.

    Position p -> s R p + t, offset v -> s R v, radius r -> s r; type flags unchanged.
    """
    tx, ty, logs, th = frame.unbind(-1)
    s = torch.exp(logs)
    c, si = torch.cos(th), torch.sin(th)

    def rot(x, y):
        return s * (c * x - si * y), s * (si * x + c * y)

    px, py = rot(f[:, 0], f[:, 1])
    vx, vy = rot(f[:, 3], f[:, 4])
    return torch.stack([px + tx, py + ty, s * f[:, 2], vx, vy, f[:, 5], f[:, 6]], -1)


class Encoder(nn.Module):
    """Per-keypoint Sim(2) reference frame head + shared MLP 128 -> 128 -> 16 (Alg. 1, lines 1-4)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.ref_head = nn.Sequential(nn.Linear(FEAT_DIM, cfg.frame_hidden), nn.SiLU(),
                                      nn.Linear(cfg.frame_hidden, 4))
        nn.init.zeros_(self.ref_head[-1].weight)  # start at the identity frame
        nn.init.zeros_(self.ref_head[-1].bias)
        self.mlp = nn.Sequential(nn.Linear(FEAT_DIM, cfg.enc_hidden), nn.SiLU(),
                                 nn.Linear(cfg.enc_hidden, cfg.enc_hidden), nn.SiLU(),
                                 nn.Linear(cfg.enc_hidden, cfg.embed_dim))

    def forward(self, feats: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        raw = self.ref_head(feats)
        # bounded frame: |t| < 0.5, scale in [1/2, 2], |theta| < pi
        frame = torch.stack([0.5 * torch.tanh(raw[:, 0]), 0.5 * torch.tanh(raw[:, 1]),
                             math.log(2.0) * torch.tanh(raw[:, 2]), math.pi * torch.tanh(raw[:, 3])], -1)
        return self.mlp(sim2_transform(feats, frame)), frame


class Router(nn.Module):
    """Shared body 16 -> 64 -> 64 feeding 11 parallel heads (Alg. 1, lines 5-15), exact output ranges."""

    HEADS = {"amplitude": 1, "decay": 1, "range": 1, "gate": 1, "sign": 1, "w_dir": 3, "w_ker": 2,
             "p": 1, "sigma": 1, "dtheta": 1, "ds": 1}

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        s = cfg.n_slots
        self.body = nn.Sequential(nn.Linear(cfg.embed_dim, cfg.router_hidden), nn.SiLU(),
                                  nn.Linear(cfg.router_hidden, cfg.router_hidden), nn.SiLU())
        self.heads = nn.ModuleDict({k: nn.Linear(cfg.router_hidden, s * d) for k, d in self.HEADS.items()})

    def forward(self, e: torch.Tensor, dir_mask: torch.Tensor) -> dict[str, torch.Tensor]:
        """Slot parameters of every keypoint row of ``e`` (obstacles, then the goal keypoint last)."""
        h = self.body(e)
        k, s, eps = e.shape[0], self.cfg.n_slots, self.cfg.eps
        out = {name: head(h).view(k, s, -1) for name, head in self.heads.items()}
        mask = dir_mask[None].expand(k, s, 3)
        ker_logits = out["w_ker"]
        if self.cfg.goal == "local":
            # obstacle keypoints (all rows but the last) neither blend the goal direction nor use the
            # goal-centred kernel; their normal is always available (also in curriculum stage 1)
            obstacle = torch.arange(k) < k - 1
            mask = mask.clone()
            mask[obstacle, :, 0] = False
            mask[obstacle, :, 1] = True
            ker_logits = ker_logits.masked_fill(obstacle[:, None, None] & (torch.arange(2) == 0), float("-inf"))
        dir_logits = out["w_dir"].masked_fill(~mask, float("-inf"))
        if self.cfg.amplitude == "exp":
            amplitude = torch.exp(AMP_LOG_MAX * torch.tanh(out["amplitude"][..., 0] / AMP_SOFTNESS))
        else:
            amplitude = F.softplus(out["amplitude"][..., 0]) + eps
        if self.cfg.goal == "local":
            rng = GOAL_RANGE_MAX * torch.sigmoid(out["range"][..., 0]) + eps
        else:
            rng = F.softplus(out["range"][..., 0]) + eps
        p = {
            "amplitude": amplitude,
            "decay": F.softplus(out["decay"][..., 0]) + eps,
            "range": rng,
            "gate": torch.sigmoid(out["gate"][..., 0]),
            "sign": torch.tanh(out["sign"][..., 0]),
            "w_dir": torch.softmax(dir_logits, -1),
            "w_ker": torch.softmax(ker_logits, -1),
            "p": torch.sigmoid(out["p"][..., 0]) * 4.5 + 0.5,
            "sigma": torch.sigmoid(out["sigma"][..., 0]) * 9.9 + 0.1,
            "dtheta": torch.tanh(out["dtheta"][..., 0]) * (math.pi / 6),
            "ds": torch.exp(torch.tanh(out["ds"][..., 0]) * math.log(2.0)),
        }
        if not self.cfg.frame_heads:
            p["dtheta"] = torch.zeros_like(p["dtheta"])
            p["ds"] = torch.ones_like(p["ds"])
        return p


def _unit(v: torch.Tensor) -> torch.Tensor:
    return v / torch.sqrt((v * v).sum(-1, keepdim=True) + 1e-18)


def goal_window(d2: torch.Tensor, reach: torch.Tensor) -> torch.Tensor:
    """(1 - d²/reach²)² inside the reach, 0 beyond: the bounded support of the local goal term (C¹ at the edge)."""
    x = torch.clamp(1.0 - d2 / reach ** 2, min=0.0)
    return x * x


def compose_lie(params: dict[str, torch.Tensor], keypoints: torch.Tensor, radii: torch.Tensor,
                goal: torch.Tensor, points: torch.Tensor, gate_mask: torch.Tensor | None = None) -> torch.Tensor:
    """Eq. (h_slot) summed as in Eq. (superposition): H(s) = sum_k sum_i g a sgn K_i(s) RotSym(B_i, v_i(s)).

    keypoints (K,2), radii (K,) (the goal's radius is unused), points (P,2) -> H components (P,3).
    Slot i uses generator i % 3. RotSym is applied in closed form through the double angle of the
    blended, Δθ-rotated direction, so no (K, 9, P, 2, 2) tensor is ever built.
    """
    K, S = params["gate"].shape
    diff = points[None] - keypoints[:, None]                      # (K,P,2)
    d2_k = (diff * diff).sum(-1)                                  # (K,P)
    inv = torch.rsqrt(d2_k + 1e-18)
    nx, ny = diff[..., 0] * inv, diff[..., 1] * inv               # obstacle normal; tangent = (-ny, nx)
    gdiff = goal[None] - points                                   # (P,2)
    d2_g = (gdiff * gdiff).sum(-1)                                # (P,)
    ginv = torch.rsqrt(d2_g + 1e-18)
    gx, gy = (gdiff[:, 0] * ginv)[None, None], (gdiff[:, 1] * ginv)[None, None]
    w = params["w_dir"][..., None]                                # (K,S,3,1)
    nx_, ny_ = nx[:, None], ny[:, None]                           # (K,1,P)
    vx = w[:, :, 0] * gx + w[:, :, 1] * nx_ - w[:, :, 2] * ny_    # (K,S,P) blended direction
    vy = w[:, :, 0] * gy + w[:, :, 1] * ny_ + w[:, :, 2] * nx_
    n2 = vx * vx + vy * vy + 1e-18
    c2, s2 = (vx * vx - vy * vy) / n2, 2.0 * vx * vy / n2          # double angle of norm(v)
    ct, st = torch.cos(2 * params["dtheta"])[..., None], torch.sin(2 * params["dtheta"])[..., None]
    c2, s2 = c2 * ct - s2 * st, s2 * ct + c2 * st                 # Rot(v, dtheta) doubles to 2 dtheta
    r_goal = params["range"] * params["ds"]                       # \hat r_i = r_i * ds_i
    is_goal = torch.zeros(K, 1, dtype=torch.bool)
    is_goal[-1] = True
    r_obs = torch.where(is_goal, r_goal, radii[:, None] * params["ds"])
    half_p = (0.5 * params["p"])[..., None]
    rate = (params["sigma"] * params["decay"])[..., None]
    k_goal = torch.exp(-rate * ((d2_g[None, None] + 1e-12) / r_goal[..., None] ** 2) ** half_p)
    k_obs = torch.exp(-rate * ((d2_k[:, None] + 1e-12) / r_obs[..., None] ** 2) ** half_p)
    kern = params["w_ker"][..., 0:1] * k_goal + params["w_ker"][..., 1:2] * k_obs      # (K,S,P)
    if "goal_window" in params:   # goal="local": the goal keypoint's terms vanish beyond a bounded reach
        kern = torch.cat([kern[:-1], kern[-1:] * goal_window(d2_g, params["goal_window"])[None, None]], 0)
    gate = params["gate"] if gate_mask is None else params["gate"] * gate_mask
    wk = (gate * params["amplitude"] * params["sign"])[..., None] * kern              # (K,S,P)
    iso, an, sh = wk[:, 0::3], wk[:, 1::3], wk[:, 2::3]
    t_iso = iso.sum((0, 1))
    an_c, an_s = (an * c2[:, 1::3]).sum((0, 1)), (an * s2[:, 1::3]).sum((0, 1))
    sh_c, sh_s = (sh * c2[:, 2::3]).sum((0, 1)), (sh * s2[:, 2::3]).sum((0, 1))
    # iso -> (1,0,1); aniso -> (c2, s2, -c2); shear -> (-s2, c2, s2)
    return torch.stack([t_iso + an_c - sh_s, an_s + sh_c, t_iso - an_c + sh_s], -1)


class MetricNet(nn.Module):
    """Scene -> metric field. ``metric(obstacles, goal, points)`` gives G (P,2,2) at query points."""

    def __init__(self, cfg: ModelConfig | None = None):
        super().__init__()
        self.cfg = cfg or ModelConfig()
        self.encoder = Encoder(self.cfg)
        self.router = Router(self.cfg)
        self.register_buffer("dir_mask", torch.ones(self.cfg.n_slots, 3, dtype=torch.bool))

    def set_stage(self, stage: int) -> None:
        """Curriculum: stage 1 goal-direction only, 2 + obstacle-normal, 3 + obstacle-tangent."""
        if stage not in (1, 2, 3):
            raise ValueError(f"stage must be 1, 2 or 3, got {stage}")
        self.dir_mask[:] = False
        self.dir_mask[:, :stage] = True

    def slot_params(self, obstacles: torch.Tensor, goal: torch.Tensor) -> dict[str, torch.Tensor]:
        """Per-keypoint, per-slot parameters (each (K, 9[, b])); keypoint order = obstacles, then goal.

        With ``goal="local"`` the ranges (used by the goal-centred kernels) are in units of the median
        obstacle radius, and a scene without obstacles has no length scale: its goal keypoint is gated off
        (H = 0, G = I everywhere)."""
        feats = keypoint_features(obstacles, goal, self.cfg.features)
        emb, frame = self.encoder(feats)
        params = self.router(emb, self.dir_mask)
        params["frame"] = frame
        if self.cfg.goal == "local":
            scale = goal_scale(obstacles.detach().cpu().double().numpy())
            params["range"] = params["range"] * scale
            params["goal_window"] = torch.tensor(GOAL_REACH * scale, dtype=goal.dtype)
            if len(obstacles) == 0:
                params["gate"] = params["gate"] * 0.0
        return params

    def gate_mask(self, params: dict[str, torch.Tensor]) -> torch.Tensor | None:
        """Hard top-k selection of slots per scene (sparse-gating ablation); None for dense gates."""
        if self.cfg.gating == "dense":
            return None
        mean_gate = params["gate"].mean(0)
        idx = torch.topk(mean_gate, self.cfg.top_k).indices
        mask = torch.zeros_like(mean_gate)
        mask[idx] = 1.0
        return mask[None].expand_as(params["gate"])

    def lie_field(self, obstacles: torch.Tensor, goal: torch.Tensor, points: torch.Tensor,
                  params: dict[str, torch.Tensor] | None = None) -> torch.Tensor:
        """Bounded H(s) components (P,3) at query points (Eq. superposition, with lie.bound_sym)."""
        params = params if params is not None else self.slot_params(obstacles, goal)
        keypoints = torch.cat([obstacles[:, :2], goal[None]], 0)
        radii = torch.cat([obstacles[:, 2], torch.ones(1, dtype=goal.dtype)])
        h = compose_lie(params, keypoints, radii, goal, points, self.gate_mask(params))
        return bound_sym(h, self.cfg.h_max)

    def metric(self, obstacles: torch.Tensor, goal: torch.Tensor, points: torch.Tensor,
               params: dict[str, torch.Tensor] | None = None) -> torch.Tensor:
        """G(s) = ExpSym(H(s)) at query points (P,2) -> (P,2,2) SPD."""
        return expsym(self.lie_field(obstacles, goal, points, params))

    def forward(self, obstacles, goal, points):
        return self.metric(obstacles, goal, points)
