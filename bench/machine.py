"""Machine and library versions, recorded with every run."""
from __future__ import annotations

import datetime
import importlib.metadata as md
import os
import platform


def _cpu_model() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "?"


def _version(dist: str) -> str:
    try:
        return md.version(dist)
    except md.PackageNotFoundError:
        return "not installed"


def info() -> dict:
    import torch

    from metric_planner_ros.core.research.results import source_commit
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "cpu": _cpu_model(), "cores": os.cpu_count(), "python": platform.python_version(),
        "platform": platform.platform(), "torch_threads": torch.get_num_threads(),
        "load_average_at_start": [round(x, 2) for x in load], "commit": source_commit(),
        "versions": {d: _version(d) for d in ("torch", "numpy", "numba", "llvmlite", "scipy", "matplotlib",
                                              "pyastar2d", "ompl", "pyinstrument", "rclpy")},
    }
