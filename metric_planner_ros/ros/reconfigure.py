"""Runtime parameters: loading what they name (checkpoint, default scene) and taking a change.

A mixin of :class:`metric_planner_ros.ros.node.MetricPlannerNode`. Every change is checked before
anything is touched (``validate_config``, the files, the limits on the state the node would be
in) and refused with a reason otherwise; an accepted change that is not only a limit commits a
scene revision and, while the node is active, replans and republishes (on a map, in the planning
worker: the change may need a new preparation of the map). While the node is unconfigured only the
cheap checks run (the files are read by the ``configure`` transition).
"""
from __future__ import annotations

import numpy as np
from rcl_interfaces.msg import SetParametersResult

from metric_planner_ros.core import MetricPlanner, Scene, default_scene, load_scene
from metric_planner_ros.ros.params import (LIMIT_PARAMS, MAX_COORDINATE, MAX_SCENE_FILE_BYTES, PARAMETERS,
                                           PLANNER_OPTIONS, ConfigError, resolve_data_path, validate_config)
from metric_planner_ros.ros.safety import never_raises
from metric_planner_ros.ros.stream import InputState


class ReconfigureMixin:
    """The checkpoint and scene loaders and the on-set-parameters callback."""

    def _load_planner(self, cfg: dict):
        options = {k: cfg[k] for k in PLANNER_OPTIONS}
        if cfg['checkpoint']:
            path = resolve_data_path(cfg['checkpoint'])
            if not path.is_file():   # directories, devices (/dev/zero) and FIFOs are never opened
                raise ConfigError(f"checkpoint '{cfg['checkpoint']}' " +
                                  ('not found' if not path.exists() else 'is not a regular file'))
            return MetricPlanner.load(str(path), **options)
        return MetricPlanner.load(None, **options)

    def _load_scene(self, path: str, cfg: dict) -> Scene:
        if not path:
            return default_scene()
        resolved = resolve_data_path(path)
        # SceneError (a ValueError) names the file and problems; the size cap bounds the parse
        scene = load_scene(resolved, max_bytes=MAX_SCENE_FILE_BYTES)
        far = [i for i, (x, y, r) in enumerate(scene.obstacles) if max(abs(x), abs(y), r) > MAX_COORDINATE]
        if far:
            raise ConfigError(f"scene '{scene.name}' ({resolved}): obstacle(s) {far[:10]} have a position or radius "
                              f"beyond {MAX_COORDINATE:g} m")
        b = [float(v) for v in scene.bounds]
        if b != cfg['bounds']:
            self.get_logger().warning(
                f"scene '{scene.name}' has bounds {b} but the node's map is the 'bounds' "
                f"parameter {cfg['bounds']}; using the parameter")
        return scene

    @staticmethod
    def _state_from_scene(scene: Scene) -> InputState:
        discs = {('scene', i): tuple(float(v) for v in row) for i, row in enumerate(scene.obstacles)}
        return InputState(discs, np.array(scene.start, dtype=float), np.array(scene.goal, dtype=float))

    @never_raises
    def _on_set_parameters(self, params) -> SetParametersResult:
        received = self._now_ns()
        with self._lock:
            configured = self._planner is not None
            current = self._cfg if configured else {n: self.get_parameter(n).value for n in PARAMETERS}
            new = dict(current)
            names = sorted({p.name for p in params if p.name in PARAMETERS})
            try:
                for p in params:
                    if p.name in PARAMETERS:
                        new[p.name] = [float(v) for v in p.value] if p.name == 'bounds' else p.value
                changed = {k for k in PARAMETERS if new[k] != current[k]}
            except Exception as e:  # noqa: BLE001 - a value of the wrong type (rclpy's checks bypassed)
                return self._refuse_parameters(f'rejected {", ".join(names)}: {type(e).__name__}: {e}')
            if not configured:          # only the cheap checks; files are read at configure
                try:
                    validate_config(new)
                except ConfigError as e:
                    return self._refuse_parameters(f'rejected {", ".join(names)}: {e}')
                for name in names:
                    self._param_problems.pop(name, None)
                return SetParametersResult(successful=True)
            if not changed:
                return SetParametersResult(successful=True)
            try:
                planner, state, reconfigure = self._prepare_parameters(new, changed)
            except Exception as e:  # noqa: BLE001 - any failure rejects the change with its reason
                reason = f'rejected {", ".join(sorted(changed))}: {e}'
                if 'checkpoint' in changed:
                    source = getattr(self._planner, 'meta', {}).get('source', 'the shipped weights')
                    reason += f'; keeping the current model ({source})'
                return self._refuse_parameters(reason)
            if planner is not self._planner or reconfigure:
                self._budget.new_planner()
            self._cfg, self._planner = new, planner
            dropped = 0
            if state is not None:
                self._discs, self._start, self._goal = state.discs, state.start, state.goal
                dropped = self._inbox.reset(state)     # pending inputs were for the replaced scene
                self._scene_discs = dict(state.discs)
            self.get_logger().info('parameters changed: ' + ', '.join(f'{k}={new[k]!r}' for k in sorted(changed)))
            if changed - set(LIMIT_PARAMS):
                self._commit_revision('parameters')
                if self._active:
                    self._request_replan('parameters', received, dropped)
            return SetParametersResult(successful=True)

    def _refuse_parameters(self, reason: str) -> SetParametersResult:
        reason = reason.replace('\n', ' ')
        self.get_logger().warning(reason)
        return SetParametersResult(successful=False, reason=reason)

    def _prepare_parameters(self, new: dict, changed: set):
        """Check a parameter change and build what it needs: (planner, new state or None, reconfigured?).

        Raises with the reason when the change cannot be taken; then nothing has changed."""
        validate_config(new)
        state = self._state_from_scene(self._load_scene(new['default_scene'], new)).with_(map=self._map) \
            if 'default_scene' in changed else None
        planner = self._load_planner(new) if 'checkpoint' in changed else self._planner
        # the limits hold for the state the node would be in (cold: the planner cache is dropped)
        discs = self._discs if state is None else state.discs
        if len(discs) > new['max_obstacles']:
            raise ConfigError(f"the scene has {len(discs)} obstacles, over max_obstacles {new['max_obstacles']}")
        if self._map is not None and self._map.width * self._map.height > new['max_map_cells']:
            raise ConfigError(f"the map has {self._map.width * self._map.height} cells, over max_map_cells "
                              f"{new['max_map_cells']}")
        estimate = self._estimate(discs, new, field=True, occupancy=self._map)
        if estimate is not None and estimate > new['max_planning_time']:
            raise ConfigError(f"estimated planning time {estimate:.3g} s on the scene ({len(discs)} obstacles, "
                              f"grid {new['grid_size']}) is over max_planning_time {new['max_planning_time']:g} s")
        reconfigure = planner is self._planner and bool(changed & set(PLANNER_OPTIONS))
        if reconfigure:
            try:
                planner.configure(**{k: new[k] for k in PLANNER_OPTIONS})
            except Exception:
                planner.configure(**{k: self._cfg[k] for k in PLANNER_OPTIONS})
                raise
        return planner, state, reconfigure
