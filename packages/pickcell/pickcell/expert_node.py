"""expert: the scripted policy as an actor of the cell.

For every new frame (depth, segmentation and parcel poses with one stamp) of an
episode in progress, deprojected with the intrinsics of the camera's camera_info, it
sends one ``execute_pick`` goal carrying that stamp (see ``pickcell.actor`` for what
every actor shares).
"""

from __future__ import annotations

from pickcell import runtime
from pickcell.actor import ACTOR_PARAMS, ActorNode
from pickcell.senders import SenderExecutor
from pickcell_core.policies.expert import ScriptedExpert
from pickcell_core.sim.camera import Deprojector, Frame, Intrinsics

PARAMS = ACTOR_PARAMS  # the nodes it takes frames and events from; the image size and intrinsics are the camera's


class ExpertNode(ActorNode):
    """Sends the scripted expert's pick for each new frame."""

    def __init__(self) -> None:
        super().__init__("expert", ("rgb", "depth", "segmentation", "poses"), PARAMS)
        self.deprojector: Deprojector | None = None
        self.start(self.params["autostart"])

    def use_camera(self, intrinsics: Intrinsics) -> str:
        self.deprojector = Deprojector(intrinsics)  # depth pixels -> robot-frame points with this camera's intrinsics
        return ""

    def choose(self, stamp: tuple[int, int], parts: dict) -> tuple[int, int] | None:
        frame = Frame(parts["rgb"], parts["depth"], self.deprojector.xyz(parts["depth"]), parts["segmentation"])
        return ScriptedExpert(self.episode.mode).act(frame, parts["poses"])


def main() -> None:
    """ros2 run pickcell expert"""
    runtime.run(ExpertNode, executor_type=SenderExecutor)
