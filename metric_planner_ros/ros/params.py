"""The node's parameters: declarations with descriptors, the checks descriptors cannot express, file paths.

Every parameter is declared with a ``ParameterDescriptor`` (type, range, description) and checked
again by ``validate_config`` in the node's on-set callback, so an invalid value is refused with a
reason and changes nothing (``ros2 param set`` prints the reason).
"""
from __future__ import annotations

import math
import os
from pathlib import Path

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

from metric_planner_ros.core.world.occupancy import DEFAULT_MAX_CELLS
from metric_planner_ros.ros.conversions import MAX_COORDINATE

PACKAGE = 'metric_planner_ros'
PLANNER_OPTIONS = ('grid_size', 'neighbourhood', 'guard', 'robot_radius', 'refine')
# Limits: changing one of these neither replans nor changes the scene revision.
LIMIT_PARAMS = ('max_obstacles', 'max_grid_cells', 'max_field_markers', 'max_planning_time', 'max_map_cells')
MAX_SCENE_FILE_BYTES = 1 << 20     # default_scene files larger than 1 MiB are refused
MIN_MAP_SPAN = 1e-3                # a map narrower than 1 mm is refused


def _descriptor(description: str, type_: int, *, fp_range=None, int_range=None,
                constraints: str = '') -> ParameterDescriptor:
    d = ParameterDescriptor(description=description, type=type_, additional_constraints=constraints)
    if fp_range is not None:
        d.floating_point_range = [FloatingPointRange(from_value=fp_range[0], to_value=fp_range[1], step=0.0)]
    if int_range is not None:
        d.integer_range = [IntegerRange(from_value=int_range[0], to_value=int_range[1], step=int_range[2])]
    return d


# name -> (default, descriptor)
PARAMETERS = {
    'global_frame': ('map', _descriptor(
        'Frame of every input and output; messages in another frame are rejected (no tf).',
        ParameterType.PARAMETER_STRING, constraints='non-empty frame id')),
    'bounds': ([-1.5, 1.5, -1.5, 1.5], _descriptor(
        'Map rectangle [xmin, xmax, ymin, ymax] in metres.', ParameterType.PARAMETER_DOUBLE_ARRAY,
        constraints='4 finite numbers within +-1e6, xmin < xmax, ymin < ymax, each span >= 1e-3')),
    'grid_size': (101, _descriptor(
        'Lattice nodes per side of the planning graph.', ParameterType.PARAMETER_INTEGER,
        int_range=(11, 401, 1))),
    'neighbourhood': (16, _descriptor(
        'Graph connectivity: 8 or 16 neighbours.', ParameterType.PARAMETER_INTEGER,
        int_range=(8, 16, 8))),
    'refine': (True, _descriptor(
        'Refine the lattice geodesic continuously.', ParameterType.PARAMETER_BOOL)),
    'guard': (True, _descriptor(
        "The core's geometric guard: never return a path that touches an obstacle.",
        ParameterType.PARAMETER_BOOL)),
    'robot_radius': (0.0, _descriptor(
        'Discs are inflated by this radius (m) for planning and checking.',
        ParameterType.PARAMETER_DOUBLE, fp_range=(0.0, 5.0))),
    'switch_margin': (0.05, _descriptor(
        "Temporal consistency of the node's own plans: keep the previous plan's side of every obstacle unless "
        'the cheapest other class is cheaper by this fraction (0 = always the cheapest: the naive replanner).',
        ParameterType.PARAMETER_DOUBLE, fp_range=(0.0, 1.0), constraints='0 <= switch_margin < 1')),
    'checkpoint': ('', _descriptor(
        'Model checkpoint file; empty = the weights shipped with the package.',
        ParameterType.PARAMETER_STRING)),
    'field_stride': (5, _descriptor(
        'Publish one metric_field ellipse every field_stride lattice nodes.',
        ParameterType.PARAMETER_INTEGER, int_range=(1, 100, 1))),
    'default_scene': ('', _descriptor(
        "Scene YAML loaded at start-up (and when set); empty = the paper's training scene.",
        ParameterType.PARAMETER_STRING)),
    'max_obstacles': (256, _descriptor(
        'Most obstacle discs the node holds; a MarkerArray that would exceed it (or that carries more '
        'than 4 markers per allowed obstacle) is refused.', ParameterType.PARAMETER_INTEGER,
        int_range=(0, 100000, 1))),
    'max_grid_cells': (401 * 401, _descriptor(
        'Most lattice cells grid_size^2 of the planning graph.', ParameterType.PARAMETER_INTEGER,
        int_range=(121, 1001 * 1001, 1))),
    'max_field_markers': (101 * 101, _descriptor(
        'Most metric_field ellipses ceil(grid_size / field_stride)^2 per published field.',
        ParameterType.PARAMETER_INTEGER, int_range=(1, 1000000, 1))),
    'allow_unknown': (False, _descriptor(
        "On a map: unknown cells (-1) are free for planning (Nav2's allow_unknown); false: they are blocked.",
        ParameterType.PARAMETER_BOOL)),
    'resolution': (0.0, _descriptor(
        "On a map: the planning lattice's spacing in metres (like a Nav2 costmap's resolution); 0 = the map's own "
        'resolution. A change prepares the map again.', ParameterType.PARAMETER_DOUBLE, fp_range=(0.0, 100.0))),
    'max_map_cells': (2000 * 2000, _descriptor(
        'Most cells width * height of a map; a larger map is refused (over 1024 + max_map_cells bytes '
        'serialized: before it is deserialised).', ParameterType.PARAMETER_INTEGER,
        int_range=(1, DEFAULT_MAX_CELLS, 1))),
    'max_planning_time': (2.0, _descriptor(
        'Seconds: an input or request whose estimated planning time exceeds this is refused '
        '(LIMIT_EXCEEDED); the measured time of every plan is in diagnostics.',
        ParameterType.PARAMETER_DOUBLE, fp_range=(0.001, 600.0))),
}


class ConfigError(ValueError):
    """A parameter value the node cannot use."""


def declare_all(node) -> dict:
    """Declare every parameter of PARAMETERS on ``node``; returns {name: problem} for refused overrides.

    An override that its descriptor refuses (wrong type, out of range) does not raise here: the
    parameter is declared with its default and the problem is returned, so the lifecycle
    ``configure`` transition can fail with that reason (and a valid value set later clears it).
    """
    problems = {}
    for name, (default, desc) in PARAMETERS.items():
        try:
            node.declare_parameter(name, default, desc)
        except (InvalidParameterValueException, InvalidParameterTypeException) as e:
            problems[name] = f"parameter '{name}': {e}".replace('\n', ' ')
            node.declare_parameter(name, default, desc, ignore_override=True)
    return problems


def resolve_data_path(path: str) -> Path:
    """Resolve a file parameter: absolute, relative to the cwd, or to the package's share dir."""
    p = Path(os.path.expanduser(path))
    if p.is_absolute() or p.exists():
        return p
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory(PACKAGE)))
    except Exception:  # noqa: BLE001 - not installed in an ament prefix
        pass
    candidates.append(Path(__file__).resolve().parents[2])   # source tree
    for base in candidates:
        for c in (base / p, base / 'config' / p):
            if c.exists():
                return c
    return p


def validate_config(cfg: dict) -> None:
    """Checks that descriptors cannot express; raises ConfigError with a reason."""
    frame = cfg['global_frame']
    if not frame or frame.strip() != frame or frame.startswith('/'):
        raise ConfigError(f"global_frame must be a non-empty frame id without spaces or a leading '/', got {frame!r}")
    b = list(cfg['bounds'])
    if len(b) != 4 or not all(math.isfinite(v) for v in b):
        raise ConfigError(f'bounds must be 4 finite numbers [xmin, xmax, ymin, ymax], got {b}')
    if not (b[0] < b[1] and b[2] < b[3]):
        raise ConfigError(f'bounds must satisfy xmin < xmax and ymin < ymax, got {b}')
    if max(abs(v) for v in b) > MAX_COORDINATE or min(b[1] - b[0], b[3] - b[2]) < MIN_MAP_SPAN:
        raise ConfigError(f'bounds must lie within +-{MAX_COORDINATE:g} m and span at least {MIN_MAP_SPAN:g} m '
                          f'per axis, got {b}')
    if cfg['neighbourhood'] not in (8, 16):
        raise ConfigError(f"neighbourhood must be 8 or 16, got {cfg['neighbourhood']}")
    if not math.isfinite(cfg['robot_radius']) or cfg['robot_radius'] < 0:
        raise ConfigError(f"robot_radius must be finite and >= 0, got {cfg['robot_radius']}")
    m = cfg['switch_margin']
    if isinstance(m, bool) or not isinstance(m, (int, float)) or not (math.isfinite(m) and 0.0 <= m < 1.0):
        raise ConfigError(f'switch_margin must be a number in [0, 1), got {m}')
    cells = cfg['grid_size'] ** 2
    if cells > cfg['max_grid_cells']:
        raise ConfigError(f"grid_size {cfg['grid_size']} gives {cells} lattice cells, over max_grid_cells "
                          f"{cfg['max_grid_cells']}")
    markers = field_marker_count(cfg)
    if markers > cfg['max_field_markers']:
        raise ConfigError(f"grid_size {cfg['grid_size']} with field_stride {cfg['field_stride']} gives {markers} "
                          f"metric_field markers, over max_field_markers {cfg['max_field_markers']} "
                          f"(raise field_stride)")
    t = cfg['max_planning_time']
    if not (math.isfinite(t) and t > 0):
        raise ConfigError(f'max_planning_time must be a finite number of seconds > 0, got {t}')


def field_marker_count(cfg: dict) -> int:
    """Ellipses in one metric_field message (without its DELETEALL)."""
    per_side = -(-int(cfg['grid_size']) // max(1, int(cfg['field_stride'])))
    return per_side * per_side


