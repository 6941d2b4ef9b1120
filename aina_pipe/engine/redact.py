"""Secrets out of what is printed or stored: the userinfo of URLs (`s3://KEY:SECRET@bucket/x`)."""
from __future__ import annotations

import re
from urllib.parse import unquote, urlsplit

_USERINFO = re.compile(r"(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*://)[^/\s@'\"]+@")


def redact_url(url: str) -> str:
    """The URL (or every URL in a text) with its userinfo replaced by ***."""
    return _USERINFO.sub(r"\g<scheme>***@", url)


def redact_text(text: str, secrets: tuple[str, ...] = ()) -> str:
    """Free text without URL userinfo and without any of `secrets` (e.g. quoted in an error)."""
    text = redact_url(text)
    for s in secrets:
        if len(s) >= 4:  # a one-letter user name would blank every such letter
            text = text.replace(s, "***")
    return text


def url_secrets(url: str) -> tuple[str, ...]:
    """The user name and password of a URL, raw and unquoted (for `redact_text`)."""
    parts = urlsplit(url)
    found = (parts.username, parts.password)
    return tuple(dict.fromkeys(v for s in found if s for v in (s, unquote(s))))


def has_userinfo(text: str) -> bool:
    """Whether the text holds a URL with credentials."""
    return bool(_USERINFO.search(text))
