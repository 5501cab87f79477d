"""
The transitions of a managed (lifecycle) node, the same for the mapper and the avoider.

A node class that starts ready to work keeps its life in four steps,
``_configure``, ``_activate``, ``_deactivate`` and ``_cleanup``; its managed
variant is ``class ManagedX(Managed, X, LifecycleNode)``, with the words it
logs at each transition (:meth:`Managed._configured_words`,
:meth:`Managed._active_words` and the two strings). A bad parameter fails
``configure`` with the reason in the log; shutdown and an error free what
``configure`` built.
"""

from __future__ import annotations

from typing import Any

from dyngrid_ros.core.params import ParamError
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn

__all__ = ['Managed']


class Managed:
    """The lifecycle callbacks over a node's four steps (see the module)."""

    starts_active = False
    #: Logged after ``deactivate`` and ``cleanup``.
    inactive_words = 'inactive'
    cleaned_words = 'cleaned up'

    def _configured_words(self, configured: Any) -> str:
        """Say what ``_configure`` built (it returned ``configured``)."""
        raise NotImplementedError

    def _active_words(self) -> str:
        """Say what the node does now that it is active."""
        raise NotImplementedError

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            configured = self._configure()
        except ParamError as error:
            self.get_logger().error(f'cannot configure: {error}')
            self._cleanup()
            return TransitionCallbackReturn.FAILURE
        self.get_logger().info(f'configured: {self._configured_words(configured)}')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._activate()
        self.get_logger().info(f'active: {self._active_words()}')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._deactivate()
        self.get_logger().info(self.inactive_words)
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._cleanup()
        self.get_logger().info(self.cleaned_words)
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._cleanup()
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._cleanup()
        return TransitionCallbackReturn.SUCCESS
