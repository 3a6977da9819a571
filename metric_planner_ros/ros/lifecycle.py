"""The managed-node (lifecycle) frame: states, transitions, ``autostart``, and a clean end.

States (lifecycle_msgs/State) and what the node does in each (README, "Lifecycle"):

- ``unconfigured``: parameters are declared (and can be set: only cheap checks run); no planner,
  no topics, no ``~/make_plan``.
- ``configure`` -> ``inactive``: read and validate the parameters, load the checkpoint and the
  default scene, create the publishers (lifecycle publishers: they drop messages while not
  active), the input subscriptions, ``~/make_plan`` and the planning worker. Any problem makes
  the transition FAIL with the reason logged, and the node stays unconfigured (and alive).
- ``inactive``: publishes nothing. Inputs update the pending state (validated as usual; refusals
  are only logged); ``~/make_plan`` answers an empty plan and logs ``make_plan refused: INACTIVE``.
- ``activate`` -> ``active``: publishers on, then one plan on the newest state, published.
- ``deactivate`` -> ``inactive``: waits for a plan in progress to finish publishing, then publishers off.
- ``cleanup`` -> ``unconfigured``: interfaces destroyed, planner and caches released.
- ``shutdown`` (from any of the three) -> ``finalized``: the callback gate closes, in-flight
  callbacks are waited for, then as cleanup.

``~/change_state``, ``~/get_state`` (and rclpy's other lifecycle services) are rclpy's own, so a
client such as nav2_lifecycle_manager drives the node (nav2's bond heartbeat is not available).
With ``autostart`` (default true) the constructor configures and activates; if that fails it
raises with the reason (the executable then exits 1: a node started alone must not sit idle).
"""
from __future__ import annotations

from lifecycle_msgs.msg import State
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from metric_planner_ros.ros.params import ConfigError
from metric_planner_ros.ros.shutdown import DRAIN_TIMEOUT, CallbackGate

SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE
AUTOSTART = ('autostart', True, ParameterDescriptor(
    description='Configure and activate at start-up (false: wait for ~/change_state, e.g. from a lifecycle '
                'manager). Read once, at construction.', type=ParameterType.PARAMETER_BOOL, read_only=True))


class ManagedNode(LifecycleNode):
    """A LifecycleNode whose transitions call four hooks, each raising with a reason on failure.

    Subclasses implement ``_configure()`` (build everything; register interfaces with
    ``_interface``), ``_activate()``, ``_deactivate()`` and ``_release()`` (drop what configure
    built; must work from any state). Interfaces registered with ``_interface`` are destroyed on
    cleanup, shutdown and error.
    """

    def __init__(self, node_name: str, **kwargs):
        super().__init__(node_name, **kwargs)
        self._gate = CallbackGate()
        self._interfaces: list = []
        self.interfaces_destroyed = 0                # entities destroyed by cleanup or shutdown so far
        self._transition_error = ''
        self.declare_parameter(*AUTOSTART)

    def _autostart(self) -> None:
        """Configure and activate when ``autostart`` is set; raise ConfigError with the reason if either fails."""
        if not self.get_parameter('autostart').value:
            self.get_logger().info("autostart is false: unconfigured, waiting for ~/change_state")
            return
        for name, trigger in (('configure', self.trigger_configure), ('activate', self.trigger_activate)):
            if trigger() != SUCCESS:
                raise ConfigError(self._transition_error or f'{name} failed')

    # ------------------------------------------------------------------ state
    @property
    def lifecycle_state(self) -> str:
        """The current state's label: 'unconfigured', 'inactive', 'active', 'finalized' (or a transition)."""
        return self._state_machine.current_state[1]

    def _interface(self, entity):
        """Register a publisher, subscription, service or guard condition created by ``_configure``."""
        self._interfaces.append(entity)
        return entity

    def _destroy_interfaces(self) -> None:
        destroy = {'LifecyclePublisher': self.destroy_lifecycle_publisher, 'Publisher': self.destroy_publisher,
                   'Subscription': self.destroy_subscription, 'Service': self.destroy_service,
                   'GuardCondition': self.destroy_guard_condition}
        while self._interfaces:
            entity = self._interfaces.pop()
            self.interfaces_destroyed += 1          # see safety.teardown_race
            destroy[type(entity).__name__](entity)

    # ------------------------------------------------------------------ transitions
    def _transition(self, name: str, hook, done: str = '') -> TransitionCallbackReturn:
        try:
            hook()
        except Exception as e:  # noqa: BLE001 - a failed transition is an answer, never an exception
            self._transition_error = f'{type(e).__name__}: {e}'.replace('\n', ' ')
            self.get_logger().error(f'{name} failed: {self._transition_error}')
            return FAILURE
        self._transition_error = ''
        if done:
            self.get_logger().info(f'{name}: {done}')
        return SUCCESS

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = self._transition('configure', self._configure)
        if result != SUCCESS:
            self._release_quietly()
        return result

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        super().on_activate(state)                  # lifecycle publishers on
        result = self._transition('activate', self._activate, 'active')
        if result != SUCCESS:                       # back to inactive: nothing publishes
            self._transition('deactivate', self._deactivate)
            super().on_deactivate(state)
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = self._transition('deactivate', self._deactivate, 'inactive: publishing nothing, make_plan refused')
        super().on_deactivate(state)                # lifecycle publishers off (even if the hook failed)
        return result

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._transition('cleanup', self._release_all, 'unconfigured: planner released')

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if not self._gate.close(DRAIN_TIMEOUT):
            self.get_logger().warning(f'shutdown: callbacks still running after {DRAIN_TIMEOUT:g} s')
        if state.state_id == State.PRIMARY_STATE_ACTIVE:
            super().on_deactivate(state)
        return self._transition('shutdown', self._release_all, 'finalized')

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release_quietly()
        return SUCCESS                              # back to unconfigured

    def _release_all(self) -> None:
        self._deactivate()
        self._release()
        self._destroy_interfaces()

    def _release_quietly(self) -> None:
        try:
            self._release_all()
        except Exception as e:  # noqa: BLE001 - already failing (or ending: then silent)
            if self.context.ok():
                self.get_logger().warning(f'release: {type(e).__name__}: {e}')

    # ------------------------------------------------------------------ the end
    def close(self) -> None:
        """End cleanly from any state: gate closed, in-flight callbacks waited for, shutdown, node destroyed.

        With a live context this is the lifecycle ``shutdown`` transition; after Ctrl-C (rclpy has
        already shut the context down) the same release runs without the transition's event.
        """
        self._gate.close(DRAIN_TIMEOUT)
        try:
            if self.context.ok() and self.lifecycle_state in ('unconfigured', 'inactive', 'active'):
                self.trigger_shutdown()
            else:
                self._release_all()
        except Exception:  # noqa: BLE001 - the context died under us: release without the transition
            self._release_quietly()
        self.destroy_node()

    def destroy_node(self) -> None:
        """Destroying the node also ends it cleanly (tests and tools destroy nodes directly)."""
        self._gate.close(DRAIN_TIMEOUT)
        if self._interfaces:
            self._release_quietly()
        super().destroy_node()

    # ------------------------------------------------------------------ hooks
    def _configure(self) -> None:
        raise NotImplementedError

    def _activate(self) -> None:
        raise NotImplementedError

    def _deactivate(self) -> None:
        raise NotImplementedError

    def _release(self) -> None:
        raise NotImplementedError
