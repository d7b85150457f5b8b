"""Cells that do not fit the trainer are said so once, not looped on (issue 20): `pickcell cells`
at its default 160 px, or under the other failure rule, beside `pickcell train dql --cells 0
--remote-cells 1 --obs-size 64` (failure rule discard)."""

from __future__ import annotations

import signal
import subprocess

import pytest

from .conftest import BIN, free_domain_id
from .test_hostile import _train

pytestmark = pytest.mark.slow


@pytest.mark.parametrize(
    ("cells_args", "refusal"),
    [
        ([], "its camera sends 160x160 px images, this run learns on 64 px: start its cells with `pickcell cells --obs-size 64`"),
        (
            ["--obs-size", "64", "--failure", "keep"],
            "its executor's failure rule is keep, this run's is discard: start its cells with `pickcell cells --failure discard`",
        ),
    ],
    ids=["size", "failure"],
)
def test_a_cell_that_does_not_fit_is_refused_once_with_the_fix_and_the_run_ends_saying_why(tmp_path, cells_args, refusal):
    domain = free_domain_id() + 24
    cells_logs = tmp_path / "cells_logs"
    cmd = [str(BIN / "pickcell"), "cells", "--host", "other", "--domain-id", str(domain), "--log-dir", str(cells_logs), "--restarts", "0"]
    cmd += cells_args
    cells = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        proc = _train(tmp_path, domain, "--cells", "0", "--remote-cells", "1", "--cells-wait", "30", "--steps", "10")
        _, err = proc.communicate(timeout=300)
    finally:
        cells.send_signal(signal.SIGINT)
        cells.communicate(timeout=60)
    log = (tmp_path / "logs" / "trainer.log").read_text()
    assert proc.returncode == 1, err[-3000:]
    assert "Traceback" not in err + log
    assert log.count(f"/other/cell_0: {refusal}") == 1, log[-3000:]
    assert "gave up after 30 s: 0 of the 1 cells asked for answer like cells" in log, log[-3000:]
    assert "dropped: /other/cell_0" in log
    assert "starts over" not in log
