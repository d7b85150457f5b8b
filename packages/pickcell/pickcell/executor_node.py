"""executor: owns the cell's physics world and runs pick attempts.

Serves ``reset_scene`` (seed, mode; the failure rule is the ``failure`` parameter) and the ``execute_pick``
action (goal: a pixel of the frame it was chosen on, with that frame's stamp, a pose in the base frame, or
both: ``pickcell.executor_goals``). The pixel becomes a point through the depth image of that frame, which
must be the frame the executor last had the camera render (a frame it did not ask for is not one to pick
on); a goal for another frame, a pixel outside the image or NaN, a pose out of view, or a goal after the
episode's end is refused in the goal callback (logged, with a count) and nothing moves; one accepted for a
frame that a pick has replaced since is aborted with outcome REJECTED. ``capture_frame`` has the camera
render the world again (an actor started mid-episode asks for it). Managed (``pickcell.managed``): configure builds the world
on the camera's size and intrinsics (its camera_info, waited for up to ``camera_wait_s``); activate serves both and goals. Publishes
``joint_states`` (positions and velocities) and the arm's links on ``tf`` at ``state_rate_hz`` of simulated time while
the world moves (30 Hz: every 8 physics steps; 0: at each waypoint), ``tf_static`` (the fixed joints, base_link -> the
camera's optical frame) and ``robot_description`` (the URDF) latched, every ``pick_result``, and ``episode`` start/end
events, and has the camera render the world (sent in the request) whenever the arm is out of its view.

The world's simulated clock (pickcell_core.sim_time: its physics steps, plus one step for each reset and attempt,
across worlds) goes out on ``clock`` (the cell's own: /cell_i/clock; the graph remaps each cell node's /clock to it) at
the state rate while the world moves (at least once a simulated second), at every change, and every CLOCK_HEARTBEAT_S
of wall time while the world stands still (so that the cell's nodes tell a live clock that stands from a dead one:
pickcell_core.clock). With ``use_sim_time:=true`` every stamp the executor sends (frames included, through the render
request) is that clock's; else the wall clock's."""

from __future__ import annotations

import math
import threading

from builtin_interfaces.msg import Time
from rclpy.action import ActionServer, GoalResponse
from rclpy.time import Time as RosTime
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from pickcell import runtime
from pickcell.arm_state import ArmState
from pickcell.conversions import OUTCOME_CODES
from pickcell.executor_camera import CameraLink, render_request, stamp_key, wait_for_intrinsics
from pickcell.executor_goals import goal_check, goal_text
from pickcell.executor_messages import action_result, episode_msg, result_msg
from pickcell.managed import AUTOSTART, ManagedNode
from pickcell.params import FRAME_PREFIX, Param, declare_all
from pickcell.qos import CLOCK, LATCHED, REQUESTS, RESULTS
from pickcell_core.sim import constants as C
from pickcell_core.sim.camera import Deprojector
from pickcell_core.sim.cell import PickingCell
from pickcell_core.sim.frames import BASE_FRAME
from pickcell_core.sim_time import SimClock, steps_between_states
from pickcell_core.task import DEFAULT_FAILURE, FAILURE_RULES, may_be_last_attempt, validate_mode
from pickcell_interfaces.action import ExecutePick
from pickcell_interfaces.msg import EpisodeEvent, PickResult
from pickcell_interfaces.srv import ResetScene

PARAMS = (
    Param("camera_wait_s", 60.0, "How long to wait at start-up for the camera's camera_info (image size, intrinsics), s", 1.0, 3600.0),
    Param(
        "state_rate_hz",
        30.0,
        "joint_states and tf per second of simulated time while the world moves (0: at each waypoint only)",
        0.0,
        1.0 / C.TIME_STEP_S,
    ),
    Param("capture_timeout_s", 10.0, "How long to wait for the camera's frame after a capture request, s", 0.1, 600.0),
    Param(
        "failure", DEFAULT_FAILURE, "What a failed attempt does: discard (the last-generated parcel goes) or keep", choices=FAILURE_RULES
    ),
    FRAME_PREFIX,
    AUTOSTART,
)
RESULT_TIMEOUT_S = 5  # a finished goal's stay (rclpy's 15 min: each is in every status message; clients ask on acceptance)
CLOCK_HEARTBEAT_S = 1.0  # the clock goes out at least this often (wall time), moving or not


class ExecutorNode(ManagedNode):
    """The cell's world, its pick primitive and its episode bookkeeping."""

    def __init__(self) -> None:
        super().__init__("executor")
        p = self.p = declare_all(self, PARAMS)
        self.capture_timeout_s, self.failure, self.prefix = p["capture_timeout_s"], p["failure"], p["frame_prefix"]
        self.state_rate_hz, self.episode_counter, self.cell, self.clock = p["state_rate_hz"], 0, None, SimClock()  # (across worlds)
        self.lock, self.use_sim_time = threading.Lock(), bool(self.get_parameter("use_sim_time").value)  # (one reset or pick at a time)
        self.camera = CameraLink(self, self.diagnostics, lambda: RosTime.from_msg(self.now()).nanoseconds, self.capture_timeout_s)
        qos = {"goal_service_qos_profile": REQUESTS, "result_service_qos_profile": REQUESTS}
        self.action_server = ActionServer(
            self, ExecutePick, "execute_pick", self.on_execute, goal_callback=self.on_goal, result_timeout=RESULT_TIMEOUT_S, **qos
        )
        self.start(p["autostart"])

    def configure(self) -> None:
        """The world, on the camera's image size; its clock, arm state, results and events."""
        intrinsics = wait_for_intrinsics(self, self.p["camera_wait_s"])
        self.obs_size = intrinsics.width_px
        self.cell = PickingCell(self.obs_size, "fast")
        self.clock_pub = self.create_publisher(Clock, "clock", CLOCK)
        self.publish_clock()
        runtime.steady_timer(self, CLOCK_HEARTBEAT_S, self.publish_clock)
        self.arm = ArmState(self, self.cell.world, self.prefix, self.now())
        self.cell.world.observer, self.cell.world.observe_every = self.on_physics, steps_between_states(self.state_rate_hz)
        self.result_pub = self.create_publisher(PickResult, "pick_result", RESULTS)
        self.episode_pub = self.create_publisher(EpisodeEvent, "episode", LATCHED)
        self.camera.use(Deprojector(intrinsics), self.obs_size)

    def cleanup(self) -> None:
        """Drop the world (and the depth frames of it); the clock counts its steps."""
        self.camera.use(None, 0)
        if self.cell is not None:
            self.clock.reset(self.cell.world.sim_steps)
            self.cell.close()
        self.cell = None

    def activate(self) -> None:
        """Serve resets and fresh frames (and take goals: ``on_goal``)."""
        self.create_service(ResetScene, "reset_scene", self.on_reset, qos_profile=REQUESTS)
        self.create_service(Trigger, "capture_frame", self.on_capture_frame, qos_profile=REQUESTS)

    # --- inputs --------------------------------------------------------------------
    def on_reset(self, request: ResetScene.Request, response: ResetScene.Response) -> ResetScene.Response:
        """New seeded wall; the first frame is captured before the answer."""
        try:
            mode = validate_mode(request.mode)
        except ValueError as err:
            response.success, response.message = False, str(err)
            self.get_logger().warning(f"refused reset (seed {request.seed}): {str(err)[:200]}")
            self.diagnostics.refuse("reset", str(err))
            return response
        with self.lock:
            self.camera.wait_rendered()  # the last episode's last frame goes out before this one starts
            self.clock.reset(self.cell.world.sim_steps)
            self.cell.reset(request.seed, mode, capture=False, failure=self.failure)
            self.episode_counter += 1
            self.diagnostics.set("episode", self.episode_counter)
            self.publish_episode(EpisodeEvent.STARTED)  # before the first frame, so recorders catch it
            self.capture()
            self.arm.publish(self.now())
        response.success, response.episode = True, self.episode_counter
        response.message = f"episode {self.episode_counter}: seed {request.seed}, mode {mode}, failure rule {self.failure}"
        return response

    def on_goal(self, goal: ExecutePick.Goal) -> GoalResponse:
        """Refuse a goal that cannot run now (bad pixel, not on the latest frame, no episode),
        logged with the count so far; accept the others."""
        reason = self.refusal(goal, depth_needed=False)[1]
        if not reason:
            self.diagnostics.count("goals")
            return GoalResponse.ACCEPT
        self.diagnostics.refuse("goal", f"{goal_text(goal)}: {reason}")
        refused = self.diagnostics.health.refused["goal"]
        self.get_logger().warning(f"refused goal {goal_text(goal)} [{refused} refused]: {reason}")
        return GoalResponse.REJECT

    def on_execute(self, goal_handle) -> ExecutePick.Result:
        """Check the goal, pick, capture the next frame, report; the action's result."""
        goal = goal_handle.request
        with self.lock:
            self.camera.wait_rendered()  # the frame of the world as it is now
            if self.camera.latest == stamp_key(goal.frame_stamp):
                self.camera.wait_depth(stamp_key(goal.frame_stamp))  # its depth image may still be on its way to us
            (pixel, position), reason = self.refusal(goal)
            if reason:
                goal_handle.abort()
                self.get_logger().warning(f"rejected goal {goal_text(goal)}: {reason}")
                self.diagnostics.refuse("goal", f"{goal_text(goal)}: {reason}")
                return action_result(self.cell, PickResult.REJECTED, math.nan, -1, reason)

            def feedback(waypoint: str) -> None:
                goal_handle.publish_feedback(ExecutePick.Feedback(waypoint=waypoint))
                if self.state_rate_hz == 0:
                    self.arm.publish(self.now())

            # The next frame is rendered while the arm finishes its motion out of view; after
            # an attempt that can end the episode, after the end is announced (so that no
            # actor acts on the last frame: the trainer still takes it as the last s').
            last = may_be_last_attempt(len(self.cell.episode.attempts), len(self.cell.world.parcels))
            xyz = self.camera.depth_frames[stamp_key(goal.frame_stamp)]
            self.clock.change()
            attempt = self.cell.pick(pixel, feedback, xyz, None if last else self.capture, position)
            self.arm.publish(self.now())
            self.result_pub.publish(result_msg(self.cell, attempt, self.episode_counter, goal.frame_stamp, self.header()))
            if self.cell.done:
                self.publish_episode(EpisodeEvent.ENDED)
            if last:
                self.capture()
        goal_handle.succeed()
        r = attempt.result
        return action_result(self.cell, OUTCOME_CODES[r.outcome.value], r.accuracy_error_m, r.parcel_id, r.outcome.value)

    def refusal(self, goal: ExecutePick.Goal, depth_needed: bool = True) -> tuple[tuple, str]:
        """((pixel, pose position or None), why the goal cannot run now: '' if it can)."""
        if not self.active:
            return (None, None), f"the executor is {self.state_label()}: it takes goals once active"
        return goal_check(goal, self.cell, self.camera, self.prefix + BASE_FRAME, depth_needed)

    def on_capture_frame(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """Have the camera render the world again: a frame to choose the next pick on."""
        with self.lock:
            if self.cell.episode is None or self.cell.done:
                response.success, response.message = False, "no episode is running: call reset_scene first"
                return response
            self.capture()
        response.success, response.message = True, f"render request {self.camera.render_requests} sent"
        return response

    # --- outputs -------------------------------------------------------------------
    def capture(self) -> None:
        """Have the camera render the world as it is now (the arm is out of view), without
        waiting: its depth frame arrives through the subscription before the next goal,
        chosen on that frame, is checked."""
        if not self.camera.ready():
            return
        self.publish_clock()  # before the frame of this moment
        self.camera.send(render_request(self.cell.world, self.episode_counter, self.now()))

    def sim_time(self) -> Time:
        """The world's simulated clock now (see the module's docstring)."""
        return RosTime(nanoseconds=self.clock.time_ns(self.cell.world.sim_steps if self.cell else 0)).to_msg()

    def now(self) -> Time:
        """The stamp of what the executor sends: simulated time under use_sim_time, else wall time."""
        return self.sim_time() if self.use_sim_time else self.get_clock().now().to_msg()

    def publish_clock(self) -> None:
        self.clock_pub.publish(Clock(clock=self.sim_time()))

    def on_physics(self) -> None:
        """Every observe_every physics steps: the clock (if something takes it: the heartbeat and each
        change send it regardless), and the arm's state at state_rate_hz."""
        if self.clock_pub.get_subscription_count():
            self.publish_clock()
        if self.state_rate_hz > 0:
            self.arm.publish(self.now())

    def header(self) -> Header:
        """The header of an episode event or pick result: stamped now, in the arm's base frame."""
        return Header(stamp=self.now(), frame_id=self.prefix + BASE_FRAME)

    def publish_episode(self, event: int) -> None:
        """Latched episode start/end event."""
        self.episode_pub.publish(episode_msg(self.cell, event, self.episode_counter, self.header()))

    def destroy_node(self) -> None:
        """Stop the camera side, then this node."""
        self.camera.destroy()
        super().destroy_node()


def main() -> None:
    """ros2 run pickcell executor"""
    runtime.run(ExecutorNode)
