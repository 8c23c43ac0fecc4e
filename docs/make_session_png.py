"""Render docs/session.png: one frame of a person's HG-DAgger session, headless.

    SDL_VIDEODRIVER=dummy python docs/make_session_png.py [OUT.png]

The novice is training seed 1's N_1 (outputs/seed/novices/seed_1.safetensors, from `dvc repro`)
and tau is the threshold stage's (outputs/threshold/seed_1.json, read as pipeline.collect
reads it) when they exist; else a scripted novice and no tau. The "person" is scripted: they
take over by steering as the car nears a stationary car in its lane and hand back 2 s later;
the novice drives on until the rollout ends. The frame saved is the prompt before rollout 2,
which says how rollout 1 ended.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np
import pygame

from hgd.algorithms.rollout import SessionEnded
from hgd.novice.ensemble import Ensemble
from hgd.person.config import SessionConfig
from hgd.protocol.person import collect_with_person
from hgd.person.window import Session
from hgd.protocol import ExpertSetup, MethodSetup
from hgd.world.config import WorldConfig
from hgd.world.geometry import OBS_DIM
from pipeline.base.layout import Layout
from pipeline.base.readers import read_tau

ROOT = Path(__file__).resolve().parent.parent
OUT = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "session.png"


class Straight:
    def act_and_doubt(self, obs: np.ndarray) -> tuple[np.ndarray, float]:
        return np.array([0.0, 4.5]), 0.01 + 0.02 * max(0.0, 1.0 - float(obs[5 if obs[1] > 0 else 6]) / 20.0)


def main() -> None:
    layout = Layout(ROOT / "outputs").for_seed(1)
    novice_file, tau_file = layout.novice(None, 0), layout.threshold()
    novice = Ensemble.from_bytes(novice_file.read_bytes(), expected_obs_dim=OBS_DIM) if novice_file.exists() else Straight()
    tau = read_tau(tau_file) if tau_file.exists() else None
    state: dict = {"takeover": None, "saved": False}
    original, draw = Session.on_step, Session.draw

    def on_step(self: Session, step) -> None:
        env = step.env
        x, y = env.state.x, env.state.y
        ahead = [ob for ob in env.layout.obstacles if 0 < ob.x - x < 22 and abs(env.world.lane_center(ob.lane) - y) < 1.2]
        if state["takeover"] is None and ahead and step.steps > 20:
            state["key"] = pygame.K_LEFT if y < 0 else pygame.K_RIGHT
            pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=state["key"]))
            state["takeover"] = step.steps
        elif state["takeover"] is not None and step.steps == state["takeover"] + 3:
            pygame.event.post(pygame.event.Event(pygame.KEYUP, key=state["key"]))
        elif state["takeover"] is not None and step.steps == state["takeover"] + 20:
            pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_SPACE))  # hand back
        original(self, step)

    def shown(self: Session, step, banner=None) -> None:  # at each prompt or panel, press return
        draw(self, step, banner)
        if banner and step.rollout == 1 and not state["saved"]:
            pygame.image.save(self.screen, str(OUT))
            state["saved"] = True
            raise SessionEnded("screenshot saved")
        if banner:
            pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_RETURN))

    Session.on_step = lambda self, step: on_step(self, step)  # type: ignore[method-assign]
    Session.draw = lambda self, step, banner=None: shown(self, step, banner)  # type: ignore[method-assign]
    try:
        collect_with_person(WorldConfig(), ExpertSetup(kind="keyboard"), MethodSetup("hgdagger"), novice, 1,
                            labels=2000, max_steps=3000, seed=4,
                            session=SessionConfig(realtime=False, threshold=tau))
    finally:
        Session.on_step, Session.draw = original, draw  # type: ignore[method-assign]
    print(f"wrote {OUT}" if state["saved"] else "rollout 2 never started: nothing written")


if __name__ == "__main__":
    main()
