"""The executor's camera link over real DDS in this process: a render request the camera does
not answer goes again after RENDER_RETRY_S, and the answer to either counts (a request lost as
the service was just matched, seen under load after an executor restart, no longer ends the
episode's frames)."""

from __future__ import annotations

import threading
import time

import rclpy
from builtin_interfaces.msg import Time
from domains import free_domain_id
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor

from pickcell.diagnostics import Diagnostics
from pickcell.executor_camera import RENDER_RETRY_S, CameraLink
from pickcell.graph import processes
from pickcell_interfaces.srv import RenderScene


def test_an_unanswered_render_request_is_sent_again_and_its_answer_counts():
    context = rclpy.Context()
    processes.init_ros(free_domain_id() + 12, context)
    asked: list[float] = []
    released = threading.Event()

    def render(request: RenderScene.Request, response: RenderScene.Response) -> RenderScene.Response:
        asked.append(time.monotonic())
        if len(asked) == 1:
            released.wait(timeout=30.0)  # the first is held (as if lost) until the test ends
        response.success, response.stamp = True, Time(sec=7, nanosec=len(asked))
        return response

    camera = rclpy.create_node("camera", context=context)
    camera.create_service(RenderScene, "camera/render_scene", render, callback_group=ReentrantCallbackGroup())
    spinner = MultiThreadedExecutor(num_threads=2, context=context)
    spinner.add_node(camera)
    threading.Thread(target=spinner.spin, daemon=True).start()
    executor = rclpy.create_node("executor", context=context)
    link = CameraLink(executor, Diagnostics(executor), time.monotonic_ns, timeout_s=10.0)
    try:
        assert link.ready()
        sent = time.monotonic()
        link.send(RenderScene.Request(episode=1, stamp=Time(sec=7)))
        link.wait_rendered()
        assert link.rendered.is_set() and link.latest == (7, 2)  # the answer to the request sent again
        assert len(asked) == 2 and asked[1] - sent >= RENDER_RETRY_S
        link.send(RenderScene.Request(episode=1, stamp=Time(sec=8)))  # an answered one goes once
        link.wait_rendered()
        time.sleep(RENDER_RETRY_S * 1.5)
        assert len(asked) == 3
    finally:
        released.set()
        link.destroy()
        spinner.shutdown()
        context.try_shutdown()
