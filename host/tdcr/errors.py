"""Exceptions the CLI turns into one line on stderr and a non-zero exit code."""


class TdcrError(Exception):
    """Base for errors a user can act on; the message says what and how to fix it."""

    exit_code = 1


class UsageError(TdcrError):
    """Bad command-line input (unparsable number, wrong count of values, NaN)."""

    exit_code = 2


class RobotFileError(TdcrError):
    """A robot description that fails validation; the message names file and key."""

    exit_code = 2


class LinkError(TdcrError):
    """The MAVLink link to a controller failed: cannot open, no answer, lost, wrong identity."""

    exit_code = 3


class LinkLostError(LinkError):
    """Controllers stopped sending heartbeats; `lost` names them (component ids)."""

    def __init__(self, message: str, lost: tuple[int, ...] = ()):
        super().__init__(message)
        self.lost = lost


class DialectMismatchError(LinkError):
    """A controller runs firmware built for another dialect; the message says how to reflash it."""


class CommandError(LinkError):
    """A COMMAND_LONG was refused or never acknowledged; `command` and `result` say which and why."""

    def __init__(self, message: str, command: int = 0, result: int | None = None,
                 reasons: tuple[str, ...] = (), signed_reply: bool = False):
        super().__init__(message)
        self.command = command
        self.result = result  # MAV_RESULT, None when no COMMAND_ACK arrived
        self.reasons = reasons  # the controller's STATUSTEXTs that came with a refusal
        self.signed_reply = signed_reply  # the COMMAND_ACK carried a signature: the sender is keyed


class ParamError(LinkError):
    """A parameter could not be read or written (unknown name, no answer, value not taken)."""


class MotionError(TdcrError):
    """A motion cannot be planned or was stopped (unreachable, too fast, not armed, fault)."""

    exit_code = 4


class MotionInterrupted(MotionError):
    """The user stopped a motion (Ctrl-C); the controllers were disarmed."""

    exit_code = 130
