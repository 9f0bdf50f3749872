"""calib.progress: the one progress report and the sub-task mapping."""
import pytest

from calib.progress import Progress, notify, within


def test_notify_calls_a_callback_and_ignores_none():
    said = []
    notify(said.append, "stage", 2, 5, "two")
    notify(None, "stage", 3, 5)
    notify(said.append, "stage", message="a message")
    assert said == [Progress("stage", 2, 5, "two"), Progress("stage", 0, 0, "a message")]


def test_within_maps_a_sub_tasks_steps_into_the_parents_count():
    said = []
    sub = within(said.append, 6, 10, stage="parent", prefix="part 2: ")
    sub(Progress("child", 1, 4, "one"))
    sub(Progress("child", 4, 4, "four"))
    sub(Progress("child", 0, 0, "just a message"))
    assert said == [Progress("parent", 7, 10, "part 2: one"), Progress("parent", 10, 10, "part 2: four"),
                    Progress("parent", 0, 0, "part 2: just a message")]   # a message stays one
    keep = within(said.append)
    keep(Progress("child", 3, 4, "x"))
    assert said[-1] == Progress("child", 3, 4, "x")
    assert within(None, 6, 10) is None


def test_progress_is_frozen_and_re_exported_by_the_experiment():
    from kinectnet.experiment import Progress as P1
    from kinectnet.experiment.context import Progress as P2
    assert P1 is Progress and P2 is Progress
    with pytest.raises(AttributeError):
        Progress("s", 1, 2).done = 2
