"""Figures the reliability tests measure, written where docs/RELIABILITY.md can quote them.

Every test that measures something calls ``write_results(name, data)``. The JSON goes to
``$RELIABILITY_RESULTS_DIR/reliability_<name>.json`` when that variable is set (the command in
docs/RELIABILITY.md sets it to docs/results), else to the pytest temporary directory's sibling
``/tmp/metric_planner_reliability/`` so a normal test run never touches the repository.
"""
from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import numpy as np


def machine() -> dict:
    load = os.getloadavg() if hasattr(os, 'getloadavg') else (None,) * 3
    return {'cpus': os.cpu_count(), 'python': platform.python_version(), 'machine': platform.machine(),
            'loadavg_1_5_15': [round(v, 2) for v in load] if load[0] is not None else None,
            'rmw': os.environ.get('RMW_IMPLEMENTATION', 'default (rmw_fastrtps_cpp)')}


def write_results(name: str, data: dict) -> Path:
    out = Path(os.environ.get('RELIABILITY_RESULTS_DIR') or '/tmp/metric_planner_reliability')
    out.mkdir(parents=True, exist_ok=True)
    path = out / f'reliability_{name}.json'
    doc = {'test': name, 'written': time.strftime('%Y-%m-%dT%H:%M:%S%z'), 'machine': machine(), **data}
    path.write_text(json.dumps(doc, indent=2, default=lambda o: o.tolist() if isinstance(o, np.ndarray) else str(o))
                    + '\n')
    return path
