"""What the explorer's server accepts: the Host header, request sizes, callback bodies.

A page of another site can make a browser send requests to ``127.0.0.1:8050`` under its own
name (DNS rebinding): the server answers only requests whose ``Host`` names the address it is
bound to (:func:`allowed_hosts`, :func:`host_allowed`). A callback request (Dash's
``/_dash-update-component``) is checked against the app's own callbacks before Dash sees it
(:func:`check_callback_body`), and each callback checks its values (:class:`BadCallback`):
a malformed one gets a one-line 4xx, never a 500 and never its own text back.

This module imports no web framework (werkzeug's exception classes only).
"""

from __future__ import annotations

import ipaddress
import json
import socket

from werkzeug.exceptions import BadRequest, Conflict

MAX_BODY_BYTES = 1 << 20
"""The largest request body served (1 MiB; a callback body is a few kB): larger gets 413."""
MAX_TEXT = 200
"""The longest text a callback value may hold (axis names, pseudo-weights, card ids)."""
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")


class BadCallback(BadRequest):
    """A callback request the explorer refuses (400), with a one-line description of what is wrong."""


class StaleCard(Conflict):
    """A card id this server did not issue: a tab from an earlier start of the explorer (409)."""


def _is_loopback(host: str) -> bool:
    if host.lower() in ("localhost", "[::1]"):
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _bracket(host: str) -> str:
    """An IPv6 address as a Host header writes it (``[::1]``); other hosts as they are, lower case."""
    host = host.strip().lower()
    try:
        if ipaddress.ip_address(host.strip("[]")).version == 6:
            return f"[{host.strip('[]')}]"
    except ValueError:
        pass
    return host


def allowed_hosts(host: str, extra=()) -> set[str]:
    """Host names (lower case, IPv6 in brackets, no port) a server bound to ``host`` answers to:
    127.0.0.1, localhost and [::1] when ``host`` is a loopback address; ``host`` itself otherwise,
    and for the any-address (``0.0.0.0``, ``::``) this machine's loopback names, host name, full
    name and addresses; plus the entries of ``extra`` (``--allow-host``: ``NAME`` at the bound
    port, or ``NAME:PORT``, kept as ``"name:port"``). ValueError for an entry that is not one."""
    names = set()
    for entry in extra:
        parsed = split_host(entry)
        if parsed is None:
            raise ValueError(f"--allow-host: give a host name or address, optionally with :PORT, got {entry!r}")
        names.add(parsed[0] if parsed[1] is None else f"{parsed[0]}:{parsed[1]}")
    if _is_loopback(host):
        return names | set(LOOPBACK_NAMES)
    if host.strip("[]") in ("0.0.0.0", "::", ""):
        names |= set(LOOPBACK_NAMES) | ({_bracket(host)} if host else set())  # the address printed
        for name in {socket.gethostname(), socket.getfqdn()}:
            names.add(name.lower())
            try:
                names |= {_bracket(info[4][0]) for info in socket.getaddrinfo(name, None)}
            except OSError:
                pass
        return names
    return names | {_bracket(host)}


def split_host(header: str) -> tuple[str, int | None] | None:
    """(name, port or None) of a Host header (``"127.0.0.1:8050"``, ``"[::1]:8050"``, ``"localhost"``),
    None if it is not one."""
    header = (header or "").strip().lower()
    if not header or len(header) > 300 or any(c in header for c in " /\\@?#"):
        return None
    if header.startswith("["):
        end = header.find("]")
        if end < 0:
            return None
        name, rest = header[: end + 1], header[end + 1:]
    else:
        name, _, port = header.partition(":")
        rest = f":{port}" if _ else ""
    if rest:
        if not (rest.startswith(":") and rest[1:].isdigit() and 0 < int(rest[1:]) < 65536):
            return None
        return name.rstrip("."), int(rest[1:])
    return name.rstrip("."), None


def host_allowed(header: str, names: set[str], port: int | None) -> bool:
    """Whether the Host ``header`` names one of ``names`` at ``port`` (None: any port; a header
    without a port means 80), or a ``"name:port"`` entry of ``names`` exactly."""
    parsed = split_host(header)
    if parsed is None:
        return False
    name, given = parsed
    given = given if given is not None else 80
    return (name in names and (port is None or given == port)) or f"{name}:{given}" in names


# -- callback bodies ------------------------------------------------------------------------------
def _declared(dependency: dict) -> tuple[object, str]:
    """(id, property) of a callback dependency as Dash's callback map holds it: a string id, or
    a dict for a pattern-matching one (values ``["ALL"]``/``["MATCH"]`` are wildcards)."""
    raw = dependency["id"]
    if raw.startswith("{"):
        return json.loads(raw), dependency["property"]
    return raw, dependency["property"]


def _id_value_ok(value) -> bool:
    return (isinstance(value, str) and len(value) <= MAX_TEXT) or (
        isinstance(value, int) and not isinstance(value, bool) and abs(value) < 2 ** 53)


def _check_one(item, declared_id, prop: str, where: str) -> None:
    if not isinstance(item, dict) or item.get("property") != prop:
        raise BadCallback(f"callback request: {where} must be {{'id', 'property': {prop!r}, 'value'}}")
    given = item.get("id")
    if isinstance(declared_id, str):
        if given != declared_id:
            raise BadCallback(f"callback request: {where} must have id {declared_id!r}")
        return
    if not isinstance(given, dict) or set(given) != set(declared_id):
        raise BadCallback(f"callback request: {where} must have an id with keys {', '.join(sorted(declared_id))}")
    for key, want in declared_id.items():
        value = given[key]
        if isinstance(want, list):  # a wildcard: any id value of the right kind
            if not _id_value_ok(value):
                raise BadCallback(f"callback request: {where}: id {key!r} must be a short string or an integer")
        elif value != want:
            raise BadCallback(f"callback request: {where} must have id {key!r} = {want!r}")


def _check_dependencies(given, declared: list[dict], what: str) -> None:
    if not isinstance(given, list) or len(given) != len(declared):
        raise BadCallback(f"callback request: {what} must be a list of {len(declared)} item(s)")
    for n, (item, dependency) in enumerate(zip(given, declared)):
        declared_id, prop = _declared(dependency)
        where = f"{what}[{n}]"
        wildcard = isinstance(declared_id, dict) and any(v == ["ALL"] for v in declared_id.values())
        if wildcard:
            if not isinstance(item, list) or len(item) > 1000:
                raise BadCallback(f"callback request: {where} must be a list (a pattern-matching input)")
            for m, one in enumerate(item):
                _check_one(one, declared_id, prop, f"{where}[{m}]")
        else:
            _check_one(item, declared_id, prop, where)


def check_callback_body(body, callback_map: dict) -> None:
    """Check a parsed callback request ``body`` against ``callback_map`` (``Dash.callback_map``):
    a known output, inputs and state in the declared number, ids and properties, short ids,
    ``changedPropIds`` a list of short strings. BadCallback (one line, naming the field) if not."""
    if not isinstance(body, dict):
        raise BadCallback("callback request: the body must be a JSON object")
    output = body.get("output")
    if not isinstance(output, str) or output not in callback_map:
        raise BadCallback("callback request: 'output' names no callback of this page (reload the page)")
    spec = callback_map[output]
    _check_dependencies(body.get("inputs"), spec.get("inputs", []), "inputs")
    _check_dependencies(body.get("state", []), spec.get("state", []), "state")
    changed = body.get("changedPropIds", [])
    if not isinstance(changed, list) or len(changed) > 1000 or not all(
            isinstance(c, str) and len(c) <= 2 * MAX_TEXT for c in changed):
        raise BadCallback("callback request: 'changedPropIds' must be a list of short strings")
    if not isinstance(body.get("outputs"), (dict, list)):
        raise BadCallback("callback request: 'outputs' must be an object or a list")
