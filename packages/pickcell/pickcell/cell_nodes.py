"""The nodes of a cell, named once: ``pickcell up`` (bringup), the launch file and
docker/compose.yaml (checked against this by a test) start these."""

CELL_NODES = ("executor", "camera", "reward")  # in every cell's namespace
ACTORS = ("expert", "policy")  # one of them per cell: the scripted expert or the learned policy
RECORDER = "recorder"  # per cell, when its episodes are recorded
GRAPH_NODES = ("trainer", "discriminator")  # once per graph (root namespace), while training
FRAMED_NODES = ("executor", "camera", "policy")  # they send frame ids: a cell's are prefixed cell_i/ (parameter frame_prefix)
