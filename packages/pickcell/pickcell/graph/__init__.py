"""The node graph as processes: starting, supervising and stopping nodes (processes), the bring-up driver of `pickcell up` (bringup)."""
