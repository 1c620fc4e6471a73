"""A third-party corrector and trainer with options of their own (tests/test_thirdparty.py):
nothing in the core knows them; they plug in by ``module:attr``."""

from __future__ import annotations

import json

from benchmark.trainers import Trainer, TrainStep
from legoeca.assembly import Pose
from legoeca.plugins import Option, boolean, option_values


class Nudge:
    """Moves every part `dx` studs along x when `move` is yes; calls each `status`."""

    OPTIONS = (
        Option("dx", float, default=0.5, bounds=(-4, 4), help="studs to move along x"),
        Option("move", boolean, default=True, help="move at all"),
        Option("status", default="position", choices=("correct", "position"), help="the call"),
    )
    name = "nudge"

    def __init__(self, env) -> None:
        self.o = option_values(self.OPTIONS, env.options)

    def correct(self, view):
        dx = self.o["dx"] if self.o["move"] else 0.0
        return [
            (self.o["status"], Pose(p.pose.x + dx, p.pose.y, p.pose.z, p.pose.yaw))
            for p in view.parts
        ]


def _fit(job) -> str:
    job.out.mkdir(parents=True, exist_ok=True)
    record = {"rate": job.options.get("rate", 0.1), "seed": job.seed, "data": str(job.data)}
    (job.out / "model.json").write_text(json.dumps(record))
    return f"fitted at rate {record['rate']}"


TRAINER = Trainer(
    "counting",
    {
        "train": TrainStep(
            _fit,
            "writes OUT/model.json",
            (Option("rate", float, default=0.1, bounds=(0, 1), help="learning rate"),),
        )
    },
)


class Corner:
    """An assembler that puts every part at (`x`, 0, 0) with yaw `yaw` (cheap, labels vary)."""

    OPTIONS = (
        Option("x", float, default=0.0, bounds=(-20, 20), help="studs along x"),
        Option("yaw", int, default=0, bounds=(0, 3), help="quarter turns"),
    )
    name = "corner"

    def __init__(self, env) -> None:
        self.o = option_values(self.OPTIONS, env.options)

    def assemble(self, step):
        return [Pose(self.o["x"], 0, 0, self.o["yaw"]) for _ in step.parts]
