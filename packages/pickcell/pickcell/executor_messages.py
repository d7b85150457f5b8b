"""What the executor tells the graph of its episodes: the ``episode`` start/end event, each
attempt's ``pick_result`` and the ``execute_pick`` action's result, from the cell's state."""

from __future__ import annotations

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import Header

from pickcell.conversions import OUTCOME_CODES
from pickcell_core.sim.cell import Attempt, PickingCell
from pickcell_interfaces.action import ExecutePick
from pickcell_interfaces.msg import EpisodeEvent, PickResult


def episode_msg(cell: PickingCell, event: int, episode: int, header: Header) -> EpisodeEvent:
    """The start (``EpisodeEvent.STARTED``) or end event of the cell's episode numbered ``episode``."""
    ep = cell.episode
    msg = EpisodeEvent(header=header, event=event, episode=episode, seed=ep.seed, mode=ep.mode)
    msg.attempts, msg.picked = len(ep.attempts), ep.picked
    return msg


def result_msg(cell: PickingCell, attempt: Attempt, episode: int, frame_stamp: Time, header: Header) -> PickResult:
    """The PickResult message of the cell's last ``attempt`` (chosen on the frame of
    ``frame_stamp``), in the episode numbered ``episode``."""
    r, ep = attempt.result, cell.episode
    return PickResult(
        header=header,
        episode=episode,
        step=len(ep.attempts) - 1,
        seed=ep.seed,
        row=attempt.pixel[0],
        col=attempt.pixel[1],
        frame_stamp=frame_stamp,
        point=Point(x=attempt.point_m[0], y=attempt.point_m[1], z=attempt.point_m[2]),
        outcome=OUTCOME_CODES[r.outcome.value],
        pick_type=PickResult.SIDE if r.pick_type == "side" else PickResult.TOP,
        accuracy_error_m=r.accuracy_error_m,
        parcel_id=r.parcel_id,
        picked=ep.picked,
        parcels_left=len(cell.world.parcels),
        task_reward=attempt.reward,
        sim_steps=r.sim_steps,
        done=cell.done,
    )


def action_result(cell: PickingCell, outcome: int, accuracy_error_m: float, parcel_id: int, message: str) -> ExecutePick.Result:
    """The ``execute_pick`` action's result, with the cell's parcels left now."""
    parcels_left = len(cell.world.parcels)
    return ExecutePick.Result(
        outcome=outcome, accuracy_error_m=accuracy_error_m, parcel_id=parcel_id, parcels_left=parcels_left, message=message
    )
