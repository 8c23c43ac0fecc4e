"""Render docs/session.png: one frame of a person's HG-DAgger session, headless.

    SDL_VIDEODRIVER=dummy python docs/make_session_png.py

The novice is outputs/seed/novice.safetensors (N_1, from `dvc repro`) and tau comes
from outputs/threshold/tau.json when they exist. The "person" is scripted: they take
over by steering left as the car nears a stationary car in its lane; the frame is
saved a few steps later.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np
import pygame

from hgd.algorithms.rollout import SessionEnded
from hgd.novice.ensemble import Ensemble
from hgd.person.config import SessionConfig
from hgd.person.session import collect_with_person
from hgd.person.window import Session
from hgd.protocol import ExpertSetup, MethodSetup
from hgd.world.config import WorldConfig
from hgd.world.geometry import OBS_DIM

ROOT = Path(__file__).resolve().parent.parent
OUT = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "session.png"


class Straight:
    def act_and_doubt(self, obs: np.ndarray) -> tuple[np.ndarray, float]:
        return np.array([0.0, 4.5]), 0.01 + 0.02 * max(0.0, 1.0 - float(obs[5 if obs[1] > 0 else 6]) / 20.0)


def main() -> None:
    novice_file, tau_file = ROOT / "outputs/seed/novice.safetensors", ROOT / "outputs/threshold/tau.json"
    novice = Ensemble.from_bytes(novice_file.read_bytes(), expected_obs_dim=OBS_DIM) if novice_file.exists() else Straight()
    tau = json.loads(tau_file.read_text()).get("tau") if tau_file.exists() else None
    state = {"takeover": None}
    original = Session.on_step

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
        original(self, step)
        if state["takeover"] is not None and step.steps == state["takeover"] + 4:
            pygame.image.save(self.screen, str(OUT))
            raise SessionEnded("screenshot saved")

    Session.on_step = lambda self, step: on_step(self, step)  # type: ignore[method-assign]
    try:
        collect_with_person(WorldConfig(), ExpertSetup(kind="keyboard"), MethodSetup("hgdagger"), novice, 1,
                            labels=2000, max_steps=3000, seed=4,
                            session=SessionConfig(realtime=False, wait_for_start=False, threshold=tau))
    finally:
        Session.on_step = original  # type: ignore[method-assign]
    print(f"wrote {OUT}" if state["takeover"] is not None else "no takeover happened: nothing written")


if __name__ == "__main__":
    main()
