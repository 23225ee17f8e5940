"""An ``ActionClient`` that may send goals from a thread other than the one spinning it.

rclpy 7.1.6 (Jazzy) registers the future of a request only after handing the request to rcl
(``send_goal_async``: ``send_goal_request`` first, then ``_pending_goal_requests[seq] = future``;
the same for cancel and result requests) and takes no lock. When an executor thread takes the
response in between, the client logs "Ignoring unexpected goal response" and the future never
completes: the caller waits forever although the server accepted (and solved) the goal. Seen in
``scripts/soak.py`` about once per 1,300 goals.

:class:`SafeActionClient` makes each request and the processing of responses mutually
exclusive: the request methods hold a lock while they send and register, and ``execute`` waits
for that lock before it looks the response up (it does not hold it while running callbacks).

Its goal, cancel and result services default to ``qos.ACTION_SERVICES`` (keep last
``qos.BURST_DEPTH``), the planner's, so that the responses to a burst of goals sent at once are
not dropped on the client side either; a ``*_service_qos_profile`` keyword overrides each.
"""
import threading

from rclpy.action import ActionClient

from . import qos


class SafeActionClient(ActionClient):
    def __init__(self, *args, **kwargs):
        self._request_lock = threading.RLock()
        for key, profile in qos.ACTION_SERVICES.items():
            kwargs.setdefault(key, profile)
        super().__init__(*args, **kwargs)

    def send_goal_async(self, *args, **kwargs):
        with self._request_lock:
            return super().send_goal_async(*args, **kwargs)

    def _cancel_goal_async(self, *args, **kwargs):
        with self._request_lock:
            return super()._cancel_goal_async(*args, **kwargs)

    def _get_result_async(self, *args, **kwargs):
        with self._request_lock:
            return super()._get_result_async(*args, **kwargs)

    async def execute(self, taken_data):
        with self._request_lock:    # a request being sent has registered its future after this
            pass
        return await super().execute(taken_data)


__all__ = ['SafeActionClient']
