"""The plugin API's version and the compatibility rule.

``API_VERSION`` is ``MAJOR.MINOR``. A plugin declares the version it was written against in a
module attribute ``NKAUTO_API = "1.0"``. It is compatible when the majors are equal and its minor
is at most ours: minors add to the contract, majors break it.
"""
from __future__ import annotations

import re

API_VERSION = "1.0"
#: the module attribute through which a plugin declares the API version it needs
DECLARATION = "NKAUTO_API"


def parse_version(text: object) -> tuple[int, int] | None:
    """``"1.2"`` -> (1, 2); ``"1"`` -> (1, 0); anything else -> None."""
    if not isinstance(text, str):
        return None
    m = re.fullmatch(r"\s*(\d{1,4})(?:\.(\d{1,4}))?\s*", text)
    if m is None:
        return None
    return int(m.group(1)), int(m.group(2) or 0)


def compatibility_problem(required: object, provided: str = API_VERSION) -> str | None:
    """None when a plugin that declares ``required`` can run on ``provided``, else why not."""
    need, have = parse_version(required), parse_version(provided)
    assert have is not None, provided
    if need is None:
        return f"declares {DECLARATION} = {required!r}, which is not a version like \"{provided}\""
    if need[0] != have[0]:
        return f"needs nkauto API {need[0]}.{need[1]}, this nkauto provides API {provided} (another major version)"
    if need[1] > have[1]:
        return f"needs nkauto API {need[0]}.{need[1]}, this nkauto provides only API {provided}"
    return None
