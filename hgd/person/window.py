"""The window of a person's session: the road, the overlay, the pacing, quit and a lost device.

Session.on_step is the rollout loop's on_step hook (hgd.algorithms.rollout.collect): before
each action is executed it draws the road (highway-env's viewer, offscreen, through the
env hgd.world.env.WeaveEnv) and the overlay -- who is in control, the novice's doubt, the
person's steering and speed, the counts, a "can't keep up" warning when a step took
longer than 1/policy_frequency -- then waits for the next tick of a pygame Clock at the
policy frequency, then reads pygame's events into the device. Esc or closing the window
ends the session (SessionEnded): the rollout in progress is discarded, every completed
one kept. A lost device (joystick unplugged) makes the car slow to a stop under a
message on screen and in the log, then ends the session the same way.

Session.rollout_ended (the session's on_rollout_end) puts how each rollout ended into words
(describe_end: finished, collision at x = ... m, left the road, time limit, the budget);
the prompt before the next rollout shows it, and Session.finish shows the last one and how
the session ended (complete, quit, device lost) until a key is pressed.
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Callable, Sequence

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame

from hgd.algorithms.methods import display_name
from hgd.algorithms.methods import method as get_method
from hgd.algorithms.records import Records
from hgd.algorithms.rollout import SessionEnded, Step
from hgd.person.config import SessionConfig
from hgd.person.devices import InputDevice
from hgd.person.expert import PersonExpert
from hgd.world.config import WorldConfig
from hgd.world.env import WeaveEnv

log = logging.getLogger(__name__)

PERSON = (255, 140, 0)  # the person drives
NOVICE = (50, 130, 255)  # the novice drives
WARN = (230, 40, 40)
TEXT = (235, 235, 235)
DIM = (150, 150, 150)
PANEL_BG = (25, 25, 30)
PANEL_HEIGHT = 100
BANNER_MARGIN = 20  # px between a banner's text and each side of the window (its box takes half)


def wrap_text(text: str, font: pygame.font.Font, width: int) -> list[str]:
    """`text` in lines that `font` renders at most `width` px wide: broken between words, and a
    word wider than the line on its own broken between characters."""
    lines: list[str] = []
    for word in text.split():
        candidate = f"{lines[-1]} {word}" if lines else word
        if lines and font.size(candidate)[0] <= width:
            lines[-1] = candidate
            continue
        while font.size(word)[0] > width and len(word) > 1:  # too long for any line: cut it
            cut = max(k for k in range(1, len(word) + 1) if k == 1 or font.size(word[:k])[0] <= width)
            lines.append(word[:cut])
            word = word[cut:]
        lines.append(word)
    return lines or [""]


def describe_end(records: Records, reason: str | None, x: float, world: WorldConfig, budget: str = "budget") -> str:
    """How a completed rollout ended, in words: `reason` is the env's (WeaveSim.end_reason; None: the
    collection's `budget` ended it), x where the car is now; then the collisions and road
    departures on the way (x where each began), except the one that ended the rollout."""
    hits = records.state[records.collision_start, 0].tolist()
    departures = records.state[records.departure_start, 0].tolist()
    if reason == "collision":
        head, hits = f"collision at x = {x:.0f} m", hits[:-1]
    elif reason in ("off road", "departure"):
        head = f"left the road at x = {departures[-1] if departures else x:.0f} m"
        departures = departures[:-1]
    elif reason == "end of road":
        head = "finished: reached the end of the road"
    elif reason == "time limit":
        head = f"time limit ({world.time_limit:g} s) at x = {x:.0f} m"
    else:
        head = f"{budget} at x = {x:.0f} m"
    events = [f"{len(xs)} {noun}{'s' if len(xs) > 1 else ''} at x = {', '.join(f'{v:.0f}' for v in xs)} m"
              for xs, noun in ((hits, "collision"), (departures, "road departure")) if xs]
    return head + (f" ({'; '.join(events)} before)" if events else "")


class Session:
    """The window, the overlay, the pacing and the quit handling of one person's session."""

    def __init__(self, expert: PersonExpert, config: SessionConfig, *, method: str, beta: float | None = None,
                 labels: int = 0, epoch: int = 0, progress: Callable[[int, int], None] | None = None) -> None:
        self.expert = expert
        self.device: InputDevice = expert.device
        self.config = config
        self.method, self.beta, self.labels_target, self.epoch = method, beta, labels, epoch
        self.screen: pygame.Surface | None = None
        self.clock = pygame.time.Clock()
        self.ended: str | None = None  # the reason, once ended
        self.message: str | None = None  # a banner over the road (lost device)
        self.late_steps = 0
        self.takeovers = 0
        self._late_until = 0.0
        self._late_ms = 0.0
        self._tick_end: float | None = None
        self._lost_at: int | None = None  # the step the device was lost at
        self.progress = progress  # progress(labels, steps) before each step
        self.env: WeaveEnv | None = None
        self.endings: list[str] = []  # how each completed rollout ended (describe_end)
        self.panel: list[str] = []  # the lines of the latest prompt or closing panel
        self.kept_labels = 0  # labels of the completed rollouts
        self._last_step: Step | None = None

    # -- window ----------------------------------------------------------------------
    def open(self, env: WeaveEnv) -> None:
        self.env = env
        pygame.display.init()
        pygame.font.init()
        self.size = (int(env.config["screen_width"]), int(env.config["screen_height"]))
        self.screen = pygame.display.set_mode((self.size[0], self.size[1] + PANEL_HEIGHT))
        self._captioned = False
        self.fonts = {size: pygame.font.SysFont(None, size) for size in (18, 22, 30)}

    def close(self) -> None:
        if self.screen is not None:
            pygame.display.quit()
            self.screen = None

    # -- the hook --------------------------------------------------------------------
    def on_step(self, step: Step) -> None:
        if self.screen is None:
            self.open(step.env)
        self._last_step = step
        self.takeovers += step.decision.takeover
        if self.progress is not None:
            self.progress(step.labels, step.steps)
        if self.expert.stopping:
            self._stopping(step)
        elif step.t == 0 and self.config.wait_for_start:
            self._wait_for_start(step)
        self.draw(step)
        pygame.display.flip()
        self._pace(step.env.world.dt)
        self.pump()

    def _pace(self, dt: float) -> None:
        now = time.perf_counter()
        if self.config.realtime and self._tick_end is not None and now - self._tick_end > dt:  # late for real time
            self.late_steps += 1
            self._late_ms = 1000 * (now - self._tick_end)
            self._late_until = now + 1.0
            if self.late_steps == 1 or self.late_steps % 100 == 0:
                log.warning("can't keep up with real time: a step took %.0f ms > %.0f ms (%d late steps so far)",
                            self._late_ms, 1000 * dt, self.late_steps)
        if self.config.realtime:
            self.clock.tick(1.0 / dt)
        self._tick_end = time.perf_counter()

    def pump(self) -> None:
        """pygame's events to the device; Esc or closing the window ends the session."""
        for event in pygame.event.get():
            self._dispatch(event)

    def _dispatch(self, event: pygame.event.Event) -> None:
        """One event: Esc or closing the window ends the session, the rest goes to the device."""
        if event.type == pygame.QUIT:
            self._end("quit", "the window was closed")
        if event.type == pygame.KEYDOWN and event.key == pygame.K_ESCAPE:
            self._end("quit", "Esc was pressed")
        self.device.handle_event(event)

    def _end(self, reason: str, why: str) -> None:
        self.ended = reason
        log.info("session ended: %s; the completed rollouts are kept, the one in progress is discarded", why)
        raise SessionEnded(reason)

    # -- between rollouts --------------------------------------------------------------
    def rollout_ended(self, records: Records) -> str:
        """For the on_rollout_end hook: how the rollout just completed ended, in words (shown on
        the next prompt or the closing panel)."""
        step, env = self._last_step, self.env
        assert step is not None and env is not None
        labels = step.labels + step.decision.labelled
        budget = (f"all {labels} labels collected" if self.labels_target and labels >= self.labels_target
                  else "the step budget reached")
        end = describe_end(records, getattr(env, "sim", env).end_reason(), env.state.x, env.world, budget)
        self.endings.append(end)
        self.kept_labels += records.n_labels
        return end

    def _last_end(self) -> list[str]:
        return [f"Rollout {len(self.endings)} ended: {self.endings[-1]}"] if self.endings else []

    def finish(self) -> None:
        """The closing panel: how the last rollout and the session ended, until a key is pressed
        (with wait_for_start; the window closes at once without it, or if it never drew a step)."""
        step = self._last_step
        if self.screen is None or step is None:
            return
        done = len(self.endings)
        current = (f"rollout {step.rollout + 1}, in progress, is discarded" if step.t > 0
                   else f"rollout {step.rollout + 1} was not started")
        why = ("Session complete" if self.ended is None else
               f"You quit; {current}" if self.ended == "quit" else f"Session ended ({self.ended}); {current}")
        self.panel = [*(self._last_end() if self.ended is None else []),
                      f"{why}: {done} completed rollout{'s' if done != 1 else ''}, {self.kept_labels} labels kept",
                      "Press any key to close the window"]
        log.info("%s", "; ".join(self.panel[:-1]))
        if not self.config.wait_for_start:
            return
        while True:
            for event in pygame.event.get():
                if event.type in (pygame.QUIT, pygame.KEYDOWN) or self.device.is_start(event):
                    return
            self.draw(step, banner=self.panel)
            pygame.display.flip()
            self.clock.tick(30)

    def _wait_for_start(self, step: Step) -> None:
        prompt = (f"Rollout {step.rollout + 1}: press {getattr(self.device.config, 'start', 'return')}"
                  f"{' or a joystick button' if self.device.kind == 'joystick' else ''} to start, Esc to finish")
        self.panel = [*self._last_end(), prompt]
        while True:
            for event in pygame.event.get():
                self._dispatch(event)
                if self.device.lost is not None:
                    self._stopping(step)
                if (event.type == pygame.KEYDOWN and event.key == pygame.K_RETURN) or self.device.is_start(event):
                    self.device.reset()
                    self._tick_end = None
                    return
            self.draw(step, banner=self.panel)
            pygame.display.flip()
            self.clock.tick(30)

    def _stopping(self, step: Step) -> None:
        """The device is lost: the person's command slows the car; end once it has stopped."""
        if self._lost_at is None:
            self._lost_at = step.steps
            self.message = (f"{self.device.lost}: slowing to a stop. The session ends when the car stops; "
                            "completed rollouts are kept.")
            log.warning("%s: the car slows to a stop, then the session ends (completed rollouts are kept)",
                        self.device.lost)
        waited = (step.steps - self._lost_at) * step.env.world.dt
        if step.env.state.speed <= self.config.stop_speed:
            why = "the car has stopped"
        elif step.t == 0:
            why = "before the next rollout"
        elif waited > self.config.stop_timeout:
            why = f"the car did not stop within {self.config.stop_timeout:g} s"
        else:
            return
        self.draw(step)
        pygame.display.flip()
        self.ended = str(self.device.lost)
        log.warning("session ended: %s (%s)", self.device.lost, why)
        raise SessionEnded(self.ended)

    # -- drawing ---------------------------------------------------------------------
    def _text(self, text: str, pos: tuple[int, int], size: int = 22, color: tuple[int, int, int] = TEXT,
              anchor: str = "topleft") -> pygame.Rect:
        surface = self.fonts[size].render(text, True, color)
        rect = surface.get_rect(**{anchor: pos})
        self.screen.blit(surface, rect)  # type: ignore[union-attr]
        return rect

    def control_label(self, step: Step) -> tuple[str, tuple[int, int, int]]:
        person = step.decision.expert_in_control
        if self.expert.stopping:
            return "STOPPING (input lost)", WARN
        entry = get_method(self.method)
        if not entry.novice_drives:  # BC: the person drives throughout
            return "YOU ARE DRIVING", PERSON
        if entry.reads_schedule:  # DAgger: a coin picks whose command is executed
            return ("YOUR command executed" if person else "NOVICE's command executed"), (PERSON if person else NOVICE)
        return ("YOU ARE DRIVING" if person else "NOVICE DRIVING"), (PERSON if person else NOVICE)

    def _doubt_fraction(self, doubt: float) -> float:
        """Where a doubt lies on the bar (log scale between doubt_range's ends, clipped)."""
        low, high = (math.log10(v) for v in self.config.doubt_range)
        return min(max((math.log10(max(doubt, 1e-300)) - low) / (high - low), 0.0), 1.0)

    def draw(self, step: Step, banner: str | Sequence[str] | None = None) -> None:
        screen, env, (width, height) = self.screen, step.env, self.size
        assert screen is not None
        label, color = self.control_label(step)
        env._sync_scene()  # our env mirrors its state into highway-env's objects: colour the ego by who drives
        ego = env.controlled_vehicles[0]
        ego.color = WARN if ego.crashed else color
        env.render()  # highway-env's viewer draws the road, the obstacles and the ego offscreen
        if not self._captioned:  # the viewer, made on the first render, names the window "Highway-env"
            pygame.display.set_caption(f"hgd: a person as the expert ({display_name(self.method)})")
            self._captioned = True
        screen.blit(env.viewer.sim_surface, (0, 0))
        pygame.draw.rect(screen, color, pygame.Rect(0, 0, width, height), 5)

        # the panel: who drives, the novice's doubt, the person's command, the counts
        panel = pygame.Rect(0, height, width, PANEL_HEIGHT)
        screen.fill(PANEL_BG, panel)
        y = height + 8
        self._text(label, (14, y), 30, color)
        self._text("labelled" if step.decision.labelled else "not labelled", (14, y + 28), 18,
                   PERSON if step.decision.labelled else DIM)

        x = 400
        self._text("novice doubt (log scale)", (x, y), 18, DIM)
        bar = pygame.Rect(x, y + 20, 200, 14)
        pygame.draw.rect(screen, (60, 60, 70), bar)
        tau = self.config.threshold if self.config.show_threshold else None
        for decade in range(math.ceil(math.log10(self.config.doubt_range[0])), math.floor(math.log10(self.config.doubt_range[1])) + 1):
            tick = x + round(200 * self._doubt_fraction(10.0**decade))
            pygame.draw.line(screen, (100, 100, 110), (tick, y + 34), (tick, y + 38))
        if math.isfinite(step.doubt):
            fill = self._doubt_fraction(step.doubt)
            high = tau is not None and step.doubt > tau
            pygame.draw.rect(screen, WARN if high else (90, 200, 120), pygame.Rect(x, y + 20, round(200 * fill), 14))
            self._text(f"{step.doubt:.3g}", (x + 208, y + 16), 22)
        else:
            self._text("no novice", (x + 208, y + 16), 22, DIM)
        if tau is not None:
            tx = x + round(200 * self._doubt_fraction(tau))
            pygame.draw.line(screen, TEXT, (tx, y + 16), (tx, y + 37), 2)
            self._text(f"tau {tau:.3g}", (tx, y + 38), 18, DIM, anchor="midtop")

        x = 700
        steering, speed = step.expert_action
        limit = getattr(self.device.config, "steering_range", env.world.max_steering)
        self._text(f"speed {env.state.speed:.1f} m/s   you: {speed:.1f} m/s", (x, y), 18, DIM)
        wheel = pygame.Rect(x, y + 20, 200, 14)
        pygame.draw.rect(screen, (60, 60, 70), wheel)
        dead = getattr(self.device.config, "dead_band", 0.0)
        pygame.draw.rect(screen, (85, 85, 95), pygame.Rect(x + 100 - round(100 * dead), y + 20, round(200 * dead) + 1, 14))
        # screen x points right; hgd's steering is positive to the left
        marker = x + 100 - round(100 * max(min(steering / limit, 1.0), -1.0))
        pygame.draw.rect(screen, PERSON, pygame.Rect(marker - 3, y + 17, 6, 20))
        self._text("your steering", (x + 208, y + 16), 18, DIM)

        mode = display_name(self.method) + (f" (beta {self.beta:.2f})" if self.beta is not None else "")
        target = f"/{self.labels_target}" if self.labels_target else ""
        self._text(f"{mode}   epoch {self.epoch}   rollout {step.rollout + 1}   t {step.t * env.world.dt:5.1f} s   "
                   f"labels {step.labels}{target}   takeovers {self.takeovers}", (14, y + 52), 22)
        self._text(self.device.hints(), (14, y + 74), 18, DIM)

        if time.perf_counter() < self._late_until:
            self._text(f"can't keep up: a step took {self._late_ms:.0f} ms > {1000 * env.world.dt:.0f} ms",
                       (width - 12, 10), 22, WARN, anchor="topright")
        messages = [(self.message, WARN)] if self.message else []
        messages += [(text, (20, 20, 20)) for text in ([banner] if isinstance(banner, str) else banner or ())]
        font = self.fonts[22]  # each message wrapped to the window's width
        lines = [(line, background) for text, background in messages
                 for line in wrap_text(text, font, width - 2 * BANNER_MARGIN)]
        for row, (text, background) in enumerate(lines):
            rendered = font.render(text, True, TEXT)
            # stacked at the bottom of the road view, clear of the ego (the viewer centres it)
            box = rendered.get_rect(center=(width // 2, height - 24 - 34 * (len(lines) - 1 - row)))
            screen.fill(background, box.inflate(20, 10))
            screen.blit(rendered, box)
