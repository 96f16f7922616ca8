"""Learning survives killed processes: the four nodes as separate processes (scripts/*, as
`ros2 run` starts them); the supervisor is killed with SIGKILL mid-learning and restarted,
then the plant is; each time the learning resumes from its checkpoint, repeats no completed
trial, and ends with the functions the core's learning with the same resets gives.

The scenario is experiments.reliability.learning_through_killed_processes (scripts/reliability
runs it too); this test judges what it reports.
"""
import os

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

from cnc_friction.experiments.reliability import (  # noqa: E402
    learning_through_killed_processes)


def test_learning_resumes_after_the_supervisor_and_then_the_plant_are_killed(tmp_path):
    o = learning_through_killed_processes(str(tmp_path))
    t1, t2 = o["kept_at_supervisor_kill"], o["kept_at_plant_kill"]
    assert t1 >= 12 and t2 >= t1 + 12, (t1, t2)
    assert o["resume_after_supervisor"].startswith("resumed learning")
    assert f"{t1} trials replayed" in o["resume_after_supervisor"], o
    # The plant's death: a stale-feedback fault on the slave, the learning stopped with a
    # clear, resumable state; every trial it accepted is in the checkpoint.
    stopped = o["after_plant_kill"]
    assert stopped["state"] == "ABORTED" and stopped["trial_count"] == t2, stopped
    assert "stale_feedback" in stopped["reason"] and "resumes" in stopped["reason"], stopped
    assert o["reset_fault"]
    assert f"{t2} trials replayed" in o["resume_after_plant"], o
    assert o["final"]["state"] == "SUCCEEDED", o["final"]
    assert not o["checkpoint_left"]
    # No completed trial ran twice: each learning takes up where the last one stopped (the
    # trial cut off runs again, from a reset machine), and ran every trial from there.
    first, second, third = o["learning_ids"]
    starts = {first: 1, second: t1 + 1, third: t2 + 1}
    ends = {first: t1 + 1, second: t2 + 1, third: o["final"]["trial_count"] + 1}
    for lid in o["learning_ids"]:
        done = [n for n, state, _ in o["trials"][lid] if state == "SUCCEEDED"]
        assert min(done) == starts[lid] and set(range(starts[lid], ends[lid])) <= set(done)
    assert o["resets"] == [1, t1 + 1, t2 + 1]
    assert o["same_as_core"]
