"""Small skills for mission files: move the gripper to another member, let go."""

from __future__ import annotations

from typing import Any

import py_trees
from py_trees.common import Status

from trusstouch.bt.behaviours import NAMESPACE, Release
from trusstouch.bt.params import Count, Seconds, checked


class MoveToMember(py_trees.behaviour.Behaviour):
    """Put the open gripper at member ``index`` of the world (the simulator's stand-in for
    climbing there; the climbing skill replaces it on a robot)."""

    def __init__(self, name: str, index: int) -> None:
        super().__init__(name)
        self.index = index
        self.gripper: Any = None

    def setup(self, **kwargs: Any) -> None:
        self.gripper = kwargs.get("gripper")
        if self.gripper is None:
            raise KeyError(f"{self.name}: setup() needs gripper=...")

    def update(self) -> Status:
        move = getattr(self.gripper, "move_to", None)
        if move is None:
            self.feedback_message = "this gripper cannot move between members"
            return Status.FAILURE
        if self.gripper.holding:
            self.feedback_message = "still holding the last member: release it first"
            return Status.FAILURE
        try:
            move(self.index)
        except IndexError:
            self.feedback_message = f"the world has no member {self.index}"
            return Status.FAILURE
        self.feedback_message = f"at member {self.index}"
        return Status.SUCCESS


@checked
def create_move_to_member(name: str = "Move to member", index: Count = 0) -> MoveToMember:
    return MoveToMember(name, index)


@checked
def create_release(name: str = "Release", timeout_s: Seconds = 5.0) -> Release:
    return Release(name, timeout_s=timeout_s, namespace=NAMESPACE)
