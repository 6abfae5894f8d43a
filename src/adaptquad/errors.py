"""Exception hierarchy of adaptquad.

Every error a user can cause by input is a :class:`ConfigError` whose message is one line naming
the field, the value given and what is allowed. The CLI turns it into exit status 2.
"""

from __future__ import annotations


class AdaptquadError(Exception):
    """Base class of all adaptquad errors."""


class ConfigError(AdaptquadError, ValueError):
    """Invalid input: a scenario, vehicle or option value that is not allowed.

    Every error a user can cause by input is one of these, raised before anything is flown
    or written where that can be known in advance. Its message is one line,
    ``"<field> = <value>: <allowed>"`` (the value as a user reads it, cut to 120
    characters). It is a :class:`ValueError` (and an ``AdaptquadError``), and it pickles
    (it crosses process boundaries from workers). The command line prints it as
    ``adaptquad: error: <message>`` on stderr, without a traceback, and exits with status 2.

    Parameters
    ----------
    field : str
        The input at fault: a dotted scenario field (``"gains.lambda"``), a vehicle field
        (``"vehicle.m"``), a command-line option (``"--samples"``) or an argument name.
    value : object
        The value given.
    allowed : str
        What is allowed instead, or why the value is refused.

    Attributes
    ----------
    field : str
        As given.
    value : object
        As given.
    allowed : str
        As given.

    Examples
    --------
    >>> import adaptquad as aq
    >>> try:
    ...     aq.load_scenario("sim3", {"gains.lambda": -1.0})
    ... except aq.ConfigError as exc:
    ...     print(exc.field, exc.value)
    ...     print(exc)
    gains.lambda -1.0
    gains.lambda = -1.0: must be > 0 (a number or a list of 4)
    >>> issubclass(aq.ConfigError, ValueError)
    True

    The command line reports it on stderr and returns exit status 2:

    >>> from adaptquad.cli import main
    >>> main(["simulate", "sim3", "--set", "gains.lambda=-1"])
    2
    """

    def __init__(self, field: str, value: object, allowed: str):
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {_short_repr(value)}: {allowed}")

    def __reduce__(self):
        return (type(self), (self.field, self.value, self.allowed))


class ResultExistsError(AdaptquadError):
    """An output folder already holds results and overwriting was not asked for."""


class FolderInUseError(ResultExistsError):
    """Another adaptquad run holds the lock of the output folder."""


class AdaptquadWarning(UserWarning):
    """Something the user should know that is not an error (e.g. a checkpoint recomputed)."""


class WorkerStartError(AdaptquadError):
    """Worker processes could not start (e.g. a script without a ``__main__`` guard)."""


MAX_VALUE_REPR = 120


def _plain(value: object) -> object:
    """Arrays and numpy numbers as plain lists and numbers (no ``array([...])`` in messages)."""
    if hasattr(value, "tolist") and type(value).__module__ == "numpy":
        value = value.tolist()
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def _short_repr(value: object) -> str:
    """The value as a user reads it (numbers, lists of numbers, quoted strings), cut to
    MAX_VALUE_REPR characters (a message stays one readable line)."""
    try:
        text = repr(_plain(value))
    except RecursionError:  # pragma: no cover - inputs are depth-checked before they get here
        text = f"<{type(value).__name__} nested too deeply>"
    if len(text) > MAX_VALUE_REPR:
        text = f"{text[:MAX_VALUE_REPR - 20]}...({len(text)} characters)"
    return text
