"""A hand-turned rig: the operator is asked to mount or turn each member, and each prompt
and answer is appended to a log (JSON lines) kept beside the dataset."""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Callable
from pathlib import Path

from trusstouch.skills.catalogue import Member
from trusstouch.skills.rig_interface import AoaMode, CollectionStopped, PairSkipped

log = logging.getLogger(__name__)
SKIP, QUIT = "skip", "quit"


class OperatorRig:
    """Ask ``ask(prompt)`` (default: the terminal) for each pair. Enter goes on; ``skip``
    skips the pair; ``quit`` (or the end of the input) stops the collection, to resume
    later; any other answer goes on and is kept as a note in the log."""

    mode: AoaMode = "prompt"

    def __init__(self, name: str, log_path: Path, ask: Callable[[str], str] = input) -> None:
        self.name, self.log_path, self.ask = name, log_path, ask
        self.mounted: str | None = None

    def present(self, member: Member, aoa_deg: float) -> None:
        verb = "turn" if self.mounted == member.id else "mount"
        prompt = (
            f"{verb} {member.id} at {aoa_deg:+.0f} deg, then press Enter "
            f"({SKIP}: skip this pair, {QUIT}: stop) > "
        )
        try:
            answer = self.ask(prompt)
        except EOFError:
            answer = None
        self._record(member, aoa_deg, prompt, answer)
        word = (answer or "").strip()
        if answer is None or word.lower() == QUIT:
            raise CollectionStopped("the operator stopped the collection")
        if word.lower() == SKIP:
            self.mounted = None
            raise PairSkipped("skipped by the operator")
        if word:
            log.info("operator's note on %s at %+g deg: %s", member.id, aoa_deg, word)
        self.mounted = member.id

    def _record(self, member: Member, aoa_deg: float, prompt: str, answer: str | None) -> None:
        entry = {
            "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "member": member.id,
            "aoa_deg": aoa_deg,
            "prompt": prompt,
            "answer": answer,
        }
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with self.log_path.open("a", encoding="utf-8") as f:
            f.write(json.dumps(entry) + "\n")
            f.flush()
            os.fsync(f.fileno())
