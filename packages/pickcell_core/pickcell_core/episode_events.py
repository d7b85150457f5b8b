"""Which end event of the running episode an actor of the cell takes.

An end event counts only with the attempts an episode can have (1 to ATTEMPTS_PER_EPISODE)
and from the process whose start event began the episode: a twin with the executor's name
in another process (a second graph, a stale one) is refused. Processes are named by the
participant of their publisher (the GID prefix, ``pickcell.senders``). Pure Python.
"""

from __future__ import annotations

from pickcell_core.sim import constants as C


def end_refusal(attempts: int, process: bytes, started_by: bytes) -> tuple[str, str]:
    """(why, sender): why an end event of the running episode with ``attempts`` attempts,
    sent by ``process``, cannot end the episode that ``started_by`` started, and who sent it
    as the refusal names them; ('', '') if it can."""
    if not 1 <= attempts <= C.ATTEMPTS_PER_EPISODE:
        return f"an end with {attempts} attempts", "its executor"
    if process != started_by:
        return "an end from another process than the one that started the episode", "a twin of its executor"
    return "", ""
