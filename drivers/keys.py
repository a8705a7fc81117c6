"""zenoh key expressions: versioned and namespaced, one place for all of them."""

from __future__ import annotations

VERSION = "@v1"
ROOT = f"trusstouch/{VERSION}"


def skill_snapshot(robot: str, skill: str = "recognise_beam") -> str:
    """Where a running mission publishes each tick's changed nodes and belief."""
    return f"{ROOT}/{robot}/skill/{skill}/snapshot"


def skill_history(robot: str, skill: str = "recognise_beam") -> str:
    """A queryable answering every snapshot the running mission has published so far (a
    viewer that joins mid-mission starts from the whole state)."""
    return f"{ROOT}/{robot}/skill/{skill}/history"


def skill_alive(robot: str, skill: str = "recognise_beam") -> str:
    """The running mission's liveliness token: viewers tell live from reconnecting by it."""
    return f"{ROOT}/{robot}/skill/{skill}/alive"


def gripper(robot: str, gripper_id: str) -> str:
    """The prefix of one gripper's keys."""
    return f"{ROOT}/{robot}/gripper/{gripper_id}"


def requests(prefix: str) -> str:
    """Every key under a node's request ``prefix``: one queryable on it answers each
    operation ``<prefix>/<op>``, and ``unknown_op`` for any other key below (or at) it."""
    return f"{prefix}/**"


def gripper_requests(robot: str, gripper_id: str) -> str:
    """The prefix of one gripper's requests."""
    return f"{gripper(robot, gripper_id)}/request"


def gripper_request(robot: str, gripper_id: str, op: str) -> str:
    """A gripper request queryable: op is grasp, release, rotate, status or calibrate."""
    return f"{gripper_requests(robot, gripper_id)}/{op}"


def gripper_tactile(robot: str, gripper_id: str) -> str:
    """The stream of tactile frames, one per grasp."""
    return f"{gripper(robot, gripper_id)}/tactile"


def gripper_state(robot: str, gripper_id: str) -> str:
    """The driver's state, published after every request it serves."""
    return f"{gripper(robot, gripper_id)}/state"


def gripper_alive(robot: str, gripper_id: str) -> str:
    """The driver's liveliness token."""
    return f"{gripper(robot, gripper_id)}/alive"


def world_requests() -> str:
    """The prefix of the simulator's world control."""
    return f"{ROOT}/sim/world"


def sim_world(op: str) -> str:
    """Simulator world control: op is load, set_aoa or reset."""
    return f"{world_requests()}/{op}"


def rig(name: str) -> str:
    """The prefix of a test rig's keys: the turntable that brings a member to an AoA."""
    return f"{ROOT}/{name}/rig"


def rig_requests(name: str) -> str:
    """The prefix of a rig's requests."""
    return f"{rig(name)}/request"


def rig_request(name: str, op: str) -> str:
    """A rig request queryable: op is mount, turn or status."""
    return f"{rig_requests(name)}/{op}"


def rig_state(name: str) -> str:
    """The rig's state (member and AoA), published after every request it serves."""
    return f"{rig(name)}/state"


def rig_alive(name: str) -> str:
    """The rig driver's liveliness token."""
    return f"{rig(name)}/alive"


def climber_requests(robot: str) -> str:
    """The prefix of a climbing robot's arm requests."""
    return f"{ROOT}/{robot}/climber/request"


def climber_request(robot: str, op: str) -> str:
    """A climbing-robot request queryable: op is move, shift, reachable, state, map or
    route. The robot's two grippers are ``gripper/end0`` and ``gripper/end1``."""
    return f"{climber_requests(robot)}/{op}"


def climber_end(end: int) -> str:
    """The gripper id of a climbing robot's end 0 or 1."""
    return f"end{end}"


def designer_requests() -> str:
    """The prefix of the designer service's requests."""
    return f"{ROOT}/designer/request"


def designer_request(op: str) -> str:
    """A designer request queryable: op is design, cancel or status."""
    return f"{designer_requests()}/{op}"


def designer_progress(job: str) -> str:
    """A design job's progress: queued, each iteration, then its end."""
    return f"{ROOT}/designer/progress/{job}"


def designer_alive() -> str:
    """The designer service's liveliness token."""
    return f"{ROOT}/designer/alive"
