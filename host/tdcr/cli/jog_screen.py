"""The jog's terminal UI: key bindings to jog commands, and the screen. The jog itself is tdcr.motion.jog.

Keys are read on one thread, the screen drawn on another. On a terminal the screen is redrawn in
place; on a pipe (tests) each changed frame is printed, at most every refresh interval.
"""

from __future__ import annotations

import math
import threading
import time
from typing import TextIO

from tdcr.errors import MotionError, UsageError
from tdcr.motion.jog import MODE_TITLES, MODES, JogSession, JogSettings, JogView
from tdcr.motion.jog_keys import TerminalKeys

# key -> axis of the motion, per mode; both arrows/page keys and letters work.
TRANSLATE_KEYS = {"right": "+x", "d": "+x", "left": "-x", "a": "-x", "up": "+y", "w": "+y", "down": "-y", "s": "-y",
                  "pageup": "+z", "r": "+z", "pagedown": "-z", "f": "-z"}
TILT_KEYS = {"up": "+x", "w": "+x", "down": "-x", "s": "-x", "right": "+y", "d": "+y", "left": "-y", "a": "-y"}
ACTUATOR_KEYS = {"up": "+", "w": "+", "pageup": "+", "r": "+", "down": "-", "s": "-", "pagedown": "-", "f": "-"}
HELP = {
    "base": "arrows / a d w s: x y   PgUp PgDn / r f: z",
    "tip": "arrows / a d w s: tip x y   PgUp PgDn / r f: along the tip",
    "tilt": "up down / w s: about tip x   left right / a d: about tip y",
    "actuator": "left right / [ ]: choose   up down PgUp PgDn / w s: pull, release",
}
COMMON_HELP = "m / 1-4 mode   +/- speed   space stop   0 straight   q / ESC quit"
QUIT_KEYS = ("q", "Q", "esc", "eof")


def handle_key(session: JogSession, key: str) -> None:
    """One key (a name from tdcr.motion.jog_keys) -> what it does to the jog."""
    command = session.command
    if key in QUIT_KEYS:
        command.say("end of input: quitting" if key == "eof" else "quit")
        command.request_quit()
        return
    mode = command.mode
    axis = {"tilt": TILT_KEYS, "actuator": ACTUATOR_KEYS}.get(mode, TRANSLATE_KEYS).get(key)
    if axis is not None:
        command.press(axis)
    elif key == "m":
        command.next_mode()
    elif key in ("1", "2", "3", "4"):
        command.set_mode(MODES[int(key) - 1])
    elif key in ("+", "="):
        command.scale_speed(2.0)
    elif key in ("-", "_"):
        command.scale_speed(0.5)
    elif key == " ":
        command.stop()
        command.say("stop")
    elif key == "0":
        command.go_home()
    elif mode == "actuator" and key in ("left", "[", "right", "]"):
        command.select_actuator(-1 if key in ("left", "[") else 1)
    elif key in ("pageup", "pagedown", "r", "f") and mode == "tilt":
        command.say("tilt turns about the tip's x and y only (its z axis is the direction itself)")


def _xyz(p) -> str:
    if p is None:
        return "   --"
    return "  ".join(f"{a} {round(float(v), 4) + 0.0:+.4f}" for a, v in zip("xyz", p)) + " m"


def _direction(d) -> str:
    if d is None:
        return "--"
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, float(d[2])))))
    return " ".join(f"{round(float(v), 3) + 0.0:+.3f}" for v in d) + f"  ({tilt:.1f} deg from base z)"


def frame(view: JogView) -> str:
    s = view.settings
    if view.mode == "tilt":
        speed = f"{math.degrees(s.tilt_speed * view.speed_factor):.2f} deg/s, step {math.degrees(s.tilt_step * view.speed_factor):.2f} deg"
    elif view.mode == "actuator":
        speed = f"{s.cable_speed * view.speed_factor * 1000:.2f} mm/s of cable, step {s.cable_step * view.speed_factor * 1000:.2f} mm"
    else:
        speed = f"{s.speed * view.speed_factor * 1000:.2f} mm/s, step {s.step * view.speed_factor * 1000:.2f} mm"
    state = view.motion or ("moving to the target" if view.moving else "still")
    cables = "  ".join(
        (f"[{v * 1000:.2f}]" if view.mode == "actuator" and i == view.actuator else f"{v * 1000:.2f}")
        for i, v in enumerate(view.commanded_cables))
    lines = [
        f"tdcr jog   mode {MODES.index(view.mode) + 1}/4: {MODE_TITLES[view.mode]}   speed {speed}",
        f"keys: {HELP[view.mode]}   {COMMON_HELP}",
        f"tip       {_xyz(view.commanded_tip)}   direction {_direction(view.commanded_direction)}",
        f"target    {_xyz(view.target_tip)}   direction {_direction(view.target_direction)}",
        f"measured  {_xyz(view.measured_tip)}   direction {_direction(view.measured_direction)}",
        f"motion    {state}" + ("   (slowed to what the actuators can follow)" if view.slowed else ""),
        f"limit     nearest: {view.nearest_limit}" + (f";  {view.boundary}" if view.boundary else ""),
        f"cables    {cables} mm",
        *view.controllers,
        *(f"> {message}" for message in view.messages),
    ]
    return "\n".join(lines)


class JogScreen:
    """Draws the jog's view: in place on a terminal, as printed frames on a pipe. On its own thread:
    a terminal that stops reading (Ctrl-S, a stalled ssh link) blocks the drawing, never the keys."""

    def __init__(self, session: JogSession, out: TextIO, refresh_s: float = 0.2):
        self.session = session
        self.out = out
        self.refresh_s = refresh_s
        self._tty = hasattr(out, "isatty") and out.isatty()
        self._last = ""
        self._last_time = 0.0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> "JogScreen":
        self._thread = threading.Thread(target=self._run, name="jog-screen", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.wait(self.refresh_s / 2):
            self.draw()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)

    def draw(self, force: bool = False) -> None:
        with self._lock:
            now = time.monotonic()
            if not force and now - self._last_time < self.refresh_s:
                return
            text = frame(self.session.view())
            if text == self._last and not force:
                return
            self._last, self._last_time = text, now
            if self._tty:
                self.out.write("\x1b[H\x1b[2J" + text + "\n")
            else:
                self.out.write(text + "\n\n")
            self.out.flush()


def run_keys(session: JogSession, fd: int, out: TextIO) -> tuple[TerminalKeys, JogScreen]:
    """Start the key thread and the screen thread; the caller streams session.feed, then closes
    the returned TerminalKeys and stops the screen."""
    screen = JogScreen(session, out)
    screen.draw(force=True)
    keys = TerminalKeys(fd, on_key=lambda key: handle_key(session, key))
    return keys.start(), screen.start()


def add_jog_options(parser) -> None:
    """The jog's own options (speeds, steps, key timing); the stream options (the jog's short
    lead, tdcr.session.JOG_LEAD_S) come with the parser."""
    defaults = JogSettings()
    parser.add_argument("--speed", type=float, default=defaults.speed * 1000, metavar="MM/S",
                        help=f"tip speed while a key is held (default {defaults.speed * 1000:g} mm/s; "
                             "slower where the actuators cannot follow)")
    parser.add_argument("--step", type=float, default=defaults.step * 1000, metavar="MM",
                        help=f"distance of a tap (default {defaults.step * 1000:g} mm)")
    parser.add_argument("--tilt-speed", type=float, default=math.degrees(defaults.tilt_speed), metavar="DEG/S",
                        help=f"turn rate in tilt mode (default {math.degrees(defaults.tilt_speed):g} deg/s)")
    parser.add_argument("--tilt-step", type=float, default=math.degrees(defaults.tilt_step), metavar="DEG",
                        help=f"turn of a tap in tilt mode (default {math.degrees(defaults.tilt_step):g} deg)")
    parser.add_argument("--cable-speed", type=float, default=defaults.cable_speed * 1000, metavar="MM/S",
                        help=f"cable speed in actuator mode (default {defaults.cable_speed * 1000:g} mm/s)")
    parser.add_argument("--cable-step", type=float, default=defaults.cable_step * 1000, metavar="MM",
                        help=f"cable travel of a tap in actuator mode (default {defaults.cable_step * 1000:g} mm)")
    parser.add_argument("--repeat-gap", type=float, default=defaults.repeat_gap * 1000, metavar="MS",
                        help="a key pressed again within this is taken as held: the terminal's auto-repeat "
                             f"delay must be shorter (default {defaults.repeat_gap * 1000:g} ms)")
    parser.add_argument("--release", type=float, default=defaults.release_after * 1000, metavar="MS",
                        help="a held key is taken as let go after this without a repeat: the terminal's "
                             f"repeat interval must be shorter (default {defaults.release_after * 1000:g} ms)")


def jog_settings(args) -> JogSettings:
    """JogSettings from the options; UsageError naming the option for a bad value."""
    values = {"speed": ("--speed", args.speed / 1000), "step": ("--step", args.step / 1000),
              "tilt_speed": ("--tilt-speed", math.radians(args.tilt_speed)),
              "tilt_step": ("--tilt-step", math.radians(args.tilt_step)),
              "cable_speed": ("--cable-speed", args.cable_speed / 1000),
              "cable_step": ("--cable-step", args.cable_step / 1000),
              "repeat_gap": ("--repeat-gap", args.repeat_gap / 1000),
              "release_after": ("--release", args.release / 1000)}
    for option, value in values.values():
        if not (math.isfinite(value) and value > 0):
            raise UsageError(f"{option} must be > 0")
    if args.step > 50 or args.cable_step > 50:
        raise UsageError("--step and --cable-step must be at most 50 mm")
    if args.tilt_step > 45:
        raise UsageError("--tilt-step must be at most 45 deg")
    try:
        return JogSettings(**{name: value for name, (_, value) in values.items()}).check()
    except MotionError as exc:
        raise UsageError(f"{exc} (--release must be below --repeat-gap)") from None


def run_jog_session(robot, settings: JogSettings, stream, fd: int, out: TextIO, arm: bool = False,
                    record=None) -> JogSession:
    """A jog with this terminal on a tdcr.session robot: the key thread, the planner, and the
    stream (armed and disarmed by the session) until a quit key. The terminal is restored
    whatever ends it."""
    from tdcr.motion.jog import controller_lines
    jog = JogSession(robot.model, robot.cables(), tick=1.0 / stream.rate, time_scale=robot.time_scale(),
                     settings=settings, speed_scale=stream.speed_scale,
                     controllers=lambda: controller_lines(robot.link))
    keys = screen = None
    try:
        keys, screen = run_keys(jog, fd, out)
        jog.start()
        robot.stream(jog.feed, arm=arm, record=record, settings=stream)
    finally:
        jog.close()
        if keys is not None:
            keys.close()
        if screen is not None:
            screen.stop()
    screen.draw(force=True)
    return jog
