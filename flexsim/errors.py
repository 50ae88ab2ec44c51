"""The one domain error a user can cause, and how its key path is written."""

from __future__ import annotations


class ScenarioError(ValueError):
    """Invalid input.  ``key`` is the dotted path of the offending scenario key (``links[0].EI``),
    or a CLI option name; the CLI prints ``error: <key>: <message>`` and exits with status 2."""

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        self.message = message
        super().__init__(f"{key}: {message}")


def one_line(text: object) -> str:
    """``text`` as it may appear in a one-line message: non-printable characters (line breaks,
    NUL, ...) escaped as Python writes them; printable text, colons included, kept verbatim (the
    CLI prints messages without rich markup or emoji codes)."""
    s = str(text)
    return s if s.isprintable() else repr(s)[1:-1]


def key_path(loc: tuple | list) -> str:
    """('links', 0, 'EI') -> 'links[0].EI'."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + one_line(part)  # keep the message on one line
    return out or "scenario"


def check_finite(integrals, key: str) -> None:
    """Refuse link data so extreme that the modal integrals overflow (e.g. L = 1e102 m)."""
    import numpy as np  # here: `flexsim --help` need not import numpy

    for name, value in vars(integrals).items():
        if isinstance(value, (np.ndarray, float)) and not np.all(np.isfinite(value)):
            raise ScenarioError(key, f"the link data give a non-finite modal integral ({name}); "
                                     "check the magnitudes of length, mass_per_length, EI")
