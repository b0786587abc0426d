"""The tuner as a managed (lifecycle) node, ``lifecycle:=true`` (rclpy.lifecycle).

A stack's lifecycle manager drives it through the ROS 2 node lifecycle with the standard services
``/tv_tuner/change_state``, ``get_state``, ``get_available_states``, ``get_available_transitions``
(and the ``transition_event`` topic):

- **unconfigured** (at start): parameters declared, nothing loaded, no subscriptions, nothing
  published;
- **configure** → *inactive*: the controller preset, the tuner (policy checkpoint, GA result)
  are loaded, the subscriptions and publishers created; the node follows every state (or
  odometry) through its CIM, so the observation is current when it is activated, but publishes
  nothing on ``/tv/w_df`` — the controller falls back to its manual weights once the last ones
  are ``w_df_timeout`` old, as with a stale tuner; a failed configure (bad checkpoint) is
  logged and leaves the node unconfigured;
- **activate** → *active*: ``/tv/w_df`` as without lifecycle; **deactivate** → *inactive*;
- **cleanup** → *unconfigured*: everything configure created is destroyed; **shutdown** →
  *finalized*.

Without ``lifecycle`` (the default) the node configures and activates itself at start-up (a bad
parameter or checkpoint exits with code 2, as before) and offers no lifecycle services.
"""

from __future__ import annotations

from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn


class ManagedTunerMixin:
    """Lifecycle callbacks of the tuner node (before ``LifecycleNodeMixin`` in the bases).

    The node provides ``configure()`` (load and create everything; raises ValueError / OSError
    on a bad parameter or file) and gates its publishing on ``active``."""

    active = False
    configured = False

    def _start_managed(self, managed: bool) -> None:
        """Unmanaged: configure (errors propagate) and activate now; managed: wait."""
        if not managed:
            self._configure_entities()
            self.trigger_configure()
            self.trigger_activate()

    def _configure_entities(self) -> None:
        before = (set(self.subscriptions), set(self.publishers), set(self.timers))
        try:
            self.configure()
        finally:  # what configure created, for cleanup (also after a failure)
            self._created = (set(self.subscriptions) - before[0],
                             set(self.publishers) - before[1], set(self.timers) - before[2])
        self.configured = True

    def _destroy_entities(self) -> None:
        subs, pubs, timers = getattr(self, "_created", (set(), set(), set()))
        for sub in subs:
            self.destroy_subscription(sub)
        for pub in pubs:
            self.destroy_publisher(pub)
        for timer in timers:
            self.destroy_timer(timer)
        self._created = (set(), set(), set())
        self.configured = False

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.configured:  # unmanaged start: configured already
            return TransitionCallbackReturn.SUCCESS
        try:
            self._configure_entities()
        except (ValueError, OSError) as exc:
            self.get_logger().error(f"configure failed: {' '.join(str(exc).split())}")
            self._destroy_entities()
            return TransitionCallbackReturn.FAILURE
        self.get_logger().info("configured (inactive: publishing nothing)")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = True
        self.get_logger().info("active: publishing /tv/w_df")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self.get_logger().info("inactive: publishing nothing")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self._destroy_entities()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        return TransitionCallbackReturn.SUCCESS
