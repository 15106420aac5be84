"""A job's stages announce themselves, are timed, and end in a table."""

import pytest

from rapolicy_ray.core.stages import Stages, duration


def test_stages_are_numbered_of_their_total_timed_and_tabled():
    lines = []
    stages = Stages(lines.append, total=2)
    with stages.stage("demonstrations"):
        pass
    with pytest.raises(RuntimeError):
        with stages.stage("SFT of the actor"):
            raise RuntimeError("the stage failed")  # a failed stage is still timed and reported
    assert lines[0] == "[stage 1/2] demonstrations" and lines[2] == "[stage 2/2] SFT of the actor"
    assert lines[1].startswith("[stage 1/2] demonstrations: ") and len(stages.times) == 2
    table = stages.table().splitlines()
    assert table[2].startswith("| demonstrations | ") and table[-1].startswith("| total | ")
    assert duration(83) == "1 min 23 s" and duration(4.24) == "4.2 s"
