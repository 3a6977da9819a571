"""ROS 2 interface of metric_planner_ros.

- :mod:`.conversions`: the only place converting between ROS messages and core objects
  (pure functions; they need the message classes but no running node).
- :mod:`.node`: the ``metric_planner`` node (topics, ``~/make_plan`` service, parameters), a managed
  node (:mod:`.lifecycle`) whose inputs are a latest-wins stream (:mod:`.stream`); :mod:`.answers`
  plans and publishes, :mod:`.reconfigure` takes parameter changes, :mod:`.shutdown` ends it cleanly.
- :mod:`.scene_publisher`: ``metric_planner_scene SCENE.yaml``.
- :mod:`.client`: ``metric_planner_client --start X Y --goal X Y``.
"""
