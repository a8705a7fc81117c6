"""zenoh key expressions: versioned and namespaced, one place for all of them."""

from __future__ import annotations

VERSION = "@v1"
ROOT = f"trusstouch/{VERSION}"


def skill_snapshot(robot: str, skill: str = "recognise_beam") -> str:
    """Where a running mission publishes each tick's changed nodes and belief."""
    return f"{ROOT}/{robot}/skill/{skill}/snapshot"


def gripper(robot: str, gripper_id: str) -> str:
    """The prefix of one gripper's keys."""
    return f"{ROOT}/{robot}/gripper/{gripper_id}"


def gripper_request(robot: str, gripper_id: str, op: str) -> str:
    """A gripper request queryable: op is grasp, release, rotate, status or calibrate."""
    return f"{gripper(robot, gripper_id)}/request/{op}"


def gripper_tactile(robot: str, gripper_id: str) -> str:
    """The stream of tactile frames, one per grasp."""
    return f"{gripper(robot, gripper_id)}/tactile"


def gripper_state(robot: str, gripper_id: str) -> str:
    """The driver's state, published after every request it serves."""
    return f"{gripper(robot, gripper_id)}/state"


def gripper_alive(robot: str, gripper_id: str) -> str:
    """The driver's liveliness token."""
    return f"{gripper(robot, gripper_id)}/alive"


def sim_world(op: str) -> str:
    """Simulator world control: op is load, set_aoa or reset."""
    return f"{ROOT}/sim/world/{op}"


def climber_request(robot: str, op: str) -> str:
    """A climbing-robot request queryable: op is move, reachable, state or map. The robot's
    two grippers are ``gripper/end0`` and ``gripper/end1``."""
    return f"{ROOT}/{robot}/climber/request/{op}"


def climber_end(end: int) -> str:
    """The gripper id of a climbing robot's end 0 or 1."""
    return f"end{end}"


def designer_request(op: str) -> str:
    """A designer request queryable: op is design, cancel or status."""
    return f"{ROOT}/designer/request/{op}"


def designer_progress(job: str) -> str:
    """A design job's progress: queued, each iteration, then its end."""
    return f"{ROOT}/designer/progress/{job}"


def designer_alive() -> str:
    """The designer service's liveliness token."""
    return f"{ROOT}/designer/alive"
