"""Training configuration: every knob of a run (``TrainConfig``) and the named recipes.

* ``paper``   the recipe of the paper taken literally: 24 A* positives (diverse through perturbed
  costs and via-points, no clearance margin), 48 penetrating negatives from random search, 101
  waypoints, white noise 0.05 redrawn each epoch, loss mean L+ / (mean L- + 0.1) + 0.01 gate
  balance, Adam 3e-3, clip 10, 3 x 200 epochs staircase curriculum, Encoder and Router body
  frozen from stage 2.  The only addition is the H bound the core always applies.
* ``single``  issue 3's recipe on the paper's single scene: the same data budget, optimiser and
  curriculum, with the fixes of docs/TRAINING.md (smooth perturbations projected out of the discs,
  a log-ratio loss with a target, direct supervision of the barrier and of a near-identity metric
  away from obstacles).
* ``default`` issue 10's recipe (docs/TRAINING.md): the invariant model (local features, a local
  goal term, log-amplitudes up to h_max = 40) trained on a distribution of scenes (the paper's
  scene plus 48 random ones, 4 per step, fresh noise and supervision points every step), with
  margins, depths and supervision bands in units of each disc's radius.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

from ..metric.model import strict_from_dict

RECIPES = ("paper", "single", "default")


# ---------------------------------------------------------------------------- configuration
@dataclass
class TrainConfig:
    """Every knob of a training run; ``recipe_config(name)`` gives the two named recipes."""

    recipe: str = "paper"
    seed: int = 0
    epochs_per_stage: int = 200
    stages: int = 3
    lr: float = 3e-3
    lr_schedule: str = "constant"       # "constant" (paper) or "cosine" (to 0 over the run: a stable last step)
    grad_clip: float = 10.0
    freeze_from_stage: int = 2          # Encoder + Router body frozen from this stage on (0 = never)
    # data
    n_pos: int = 24
    n_neg: int = 48
    waypoints: int = 101
    astar_grid: int = 81                # A* lattice (nodes per side) over the scene bounds
    pos_margin: float = 0.0             # clearance the A* positives keep from every rim
    pos_max_ratio: float = 1.6          # reject positives longer than this x the shortest A* path
    neg_min_depth: float = 0.0          # negatives must penetrate deeper than this
    # noise, redrawn every epoch, on the interior waypoints
    noise: float = 0.05
    noise_kind: str = "white"           # "white" (iid per waypoint) or "smooth" (low-frequency modes)
    noise_modes: int = 4                # smooth: sine modes sin(k pi t), k = 1..modes
    noise_negatives: bool = True
    project: bool = False               # push noisy positive waypoints out of the discs
    project_margin: float = 0.01        # ... to this distance outside the rim
    # loss
    loss: str = "ratio"                 # "ratio" (paper) or "logratio"
    eps: float = 0.1                    # ratio: mean L+ / (mean L- + eps)
    gate_balance: float = 0.01          # weight of sum_i (g_i - mean g)^2
    sep_target: float = 1e4             # logratio: no reward beyond mean L-/len > sep_target
    pos_weight: float = 1.0             # logratio: weight of mean (log L+/len)^2
    # direct supervision of H (0 = off)
    barrier_weight: float = 0.0         # inside the discs: n^T H n >= inner_target for rho <= inner_frac r
    inner_frac: float = 0.85
    inner_target: float = 18.0
    rim_target: float = 2.0             # n^T H n >= rim_target for rho in [inner_frac r, r]
    tangent_min: float = 0.0            # t^T H t >= tangent_min inside the discs
    free_weight: float = 0.0            # |H|_F <= free_tol beyond r + free_margin from every disc
    free_margin: float = 0.1
    free_tol: float = 0.05
    neg_eig_tol: float = 0.05           # lambda_min(H) >= -neg_eig_tol at every supervision point
    n_sup: int = 2048                   # supervision points per epoch (per scene of a step)
    # a distribution of training scenes (issue 10); pool = 0: the paper's single training scene
    pool: int = 0                       # random training scenes beside the paper's one
    scenes_per_step: int = 1            # scenes of the pool in each optimiser step (a fresh draw every step)
    pool_discs: tuple = (1, 8)          # discs per random scene
    pool_radius: tuple = (0.08, 0.6)    # radius range (log-uniform)
    pool_clusters: float = 0.3          # fraction of random scenes with a chain of overlapping discs (walls)
    relative: bool = False              # margins, depths and supervision bands in units of each disc's radius
    free_band: float = 0.3              # width of the free-space annuli round each disc (x r when relative)
    # model
    model: dict = field(default_factory=dict)   # ModelConfig overrides (ablations)
    # misc
    deterministic: bool = True
    threads: int = 0                    # torch threads (0 = leave as is)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        return strict_from_dict(cls, d, "training")

    def total_epochs(self) -> int:
        return self.stages * self.epochs_per_stage


def recipe_config(name: str, **overrides) -> TrainConfig:
    """The named recipe (``paper`` or ``default``) with optional field overrides."""
    if name == "paper":
        cfg = TrainConfig(recipe="paper")
    elif name == "single":
        cfg = TrainConfig(
            recipe="single",
            pos_margin=0.02, neg_min_depth=0.05,
            noise_kind="smooth", project=True, project_margin=0.01,
            loss="logratio", sep_target=1e4, pos_weight=1.0,
            barrier_weight=1.0, free_weight=1.0,
        )
    elif name == "default":
        cfg = TrainConfig(
            recipe="default",
            stages=1, epochs_per_stage=600, freeze_from_stage=0, lr_schedule="cosine",
            n_pos=8, n_neg=16, pool=48, scenes_per_step=4, relative=True,
            pos_margin=0.05, neg_min_depth=0.02,
            noise_kind="smooth", project=True, project_margin=0.05,
            loss="logratio", sep_target=1e5, pos_weight=1.0,
            barrier_weight=1.0, inner_frac=0.97, inner_target=36.0, rim_target=24.0,
            free_weight=1.0, free_margin=0.05, free_tol=0.05, n_sup=1024,
            model={"features": "local", "goal": "local", "amplitude": "exp", "h_max": 40.0},
        )
    else:
        raise ValueError(f"unknown recipe {name!r}; known: {', '.join(RECIPES)}")
    return replace(cfg, **overrides) if overrides else cfg
