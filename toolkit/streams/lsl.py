"""pylsl, loaded so that nothing leaves the machine unless asked, and the few LSL operations the
toolkit shares: finding streams by name or type, channel labels, refusing duplicate names.

liblsl discovers streams by multicast and broadcast on every interface by default. Unless
``network="lab"``, :func:`load` points liblsl at the configuration shipped here
(``lsl_api.cfg``: IPv6 off, resolve scope ``machine``, discovery queries to ``127.0.0.1`` only,
the multicast listener bound to ``127.0.0.1``) through ``LSLAPICFG`` before pylsl is imported;
liblsl reads it once per process. liblsl's TCP data server and unicast responder still listen on
every interface (it has no setting for them). With ``"lab"`` liblsl's own search applies (a
``LSLAPICFG`` the user set, ``lsl_api.cfg`` in the working folder, ``~/lsl_api/``, ``/etc/lsl_api/``).
"""

from __future__ import annotations

import importlib
import math
import os
import sys
import time
from pathlib import Path

from toolkit.errors import SynergyError, SynergyInputError

CONFIG = Path(__file__).with_name("lsl_api.cfg")
"""The machine-only liblsl configuration."""
NETWORKS = ("machine", "lab")
"""``machine``: loopback only (default); ``lab``: liblsl's own configuration, the lab's network."""

_loaded: dict[str, str] = {}


def load(network: str = "machine"):
    """The ``pylsl`` module, with liblsl configured for ``network`` (module notes). Refuses a
    second network in one process (liblsl reads its configuration once) and a missing pylsl."""
    if network not in NETWORKS:
        raise SynergyInputError(f"--network: {network!r} is not one of {', '.join(NETWORKS)}")
    if _loaded and _loaded["network"] != network:
        raise SynergyInputError(f"--network {network}: liblsl is already configured for {_loaded['network']} "
                                "in this process")
    if "pylsl" not in sys.modules:
        if network == "machine":
            os.environ["LSLAPICFG"] = str(CONFIG)
        elif os.environ.get("LSLAPICFG") == str(CONFIG):
            del os.environ["LSLAPICFG"]  # inherited from a machine-only parent: use the lab's own
    elif not _loaded and network == "machine" and os.environ.get("LSLAPICFG") != str(CONFIG):
        raise SynergyInputError("pylsl was imported before the toolkit could restrict liblsl to this machine; "
                                "import toolkit.streams first or pass --network lab")
    try:
        import pylsl
    except (ImportError, RuntimeError) as exc:
        raise SynergyError(f"pylsl (Lab Streaming Layer) cannot be loaded: {exc}; install it with "
                           "`pip install pylsl`") from None
    _loaded["network"] = network
    return pylsl


def lost_error(pylsl) -> type[Exception]:
    """pylsl's exception for a stream whose outlet closed (``pylsl.util.LostError``)."""
    return importlib.import_module(f"{pylsl.__name__}.util").LostError


def labels(info) -> list[str]:
    """The channel labels of a full ``StreamInfo`` (``desc/channels/channel/label``), ``""``
    where a channel has none; as many as the stream has channels."""
    out: list[str] = []
    channel = info.desc().child("channels").child("channel")
    while not channel.empty() and len(out) < info.channel_count():
        out.append(channel.child_value("label"))
        channel = channel.next_sibling("channel")
    return out + [""] * (info.channel_count() - len(out))


def sample_period(info) -> float | None:
    """The period (s) a stream's samples stand for when it says so (``desc/synergy/dt``, as a
    log published faster than real time does), else None."""
    text = info.desc().child("synergy").child_value("dt")
    try:
        dt = float(text)
    except ValueError:
        return None
    return dt if math.isfinite(dt) and dt > 0 else None


def describe(info, names, units) -> None:
    """Append the channel ``names`` and ``units`` to ``info``'s description (the XDF convention
    LabRecorder and most LSL software read)."""
    channels = info.desc().append_child("channels")
    for name, unit in zip(names, units, strict=True):
        ch = channels.append_child("channel")
        ch.append_child_value("label", name)
        ch.append_child_value("unit", unit)


def matches(info, pattern: str) -> bool:
    """``pattern`` names the stream: its name, a prefix of its name followed by ``-``, or its type."""
    name = info.name()
    return name == pattern or name.startswith(pattern + "-") or info.type() == pattern


def where(info) -> str:
    return f"source_id {info.source_id()!r} on host {info.hostname()!r}"


def refuse_duplicates(infos) -> None:
    """``SynergyInputError`` when two of the streams ``infos`` share a name: which one a
    consumer follows would be chance."""
    seen: dict = {}
    for info in infos:
        other = seen.setdefault(info.name(), info)
        if other is not info and other.uid() != info.uid():
            raise SynergyInputError(
                f"two LSL streams are named {info.name()!r} ({where(other)}; {where(info)}): stop one or give "
                "it another name")


def resolve_all(pylsl, patterns=(), wait: float = 0.0, settle: float = 1.0) -> list:
    """Every stream on the network, found in passes of ``settle`` s until a pass adds none
    (liblsl finds a stream's unicast responder only after a few hundred ms) and, while none is
    named by ``patterns`` (:func:`matches`), for up to ``wait`` s."""
    deadline = time.monotonic() + wait
    seen: dict = {}
    while True:
        new = [i for i in pylsl.resolve_streams(wait_time=settle) if i.uid() not in seen]
        seen.update((i.uid(), i) for i in new)
        named = not patterns or any(matches(i, p) for i in seen.values() for p in patterns)
        if named and not new or not named and time.monotonic() >= deadline:
            return list(seen.values())


def find(pylsl, patterns, wait: float) -> tuple[list, list]:
    """``(named, all)``: the streams named by ``patterns`` (sorted by name; two of one name
    refused) and every stream seen (:func:`resolve_all`)."""
    seen = resolve_all(pylsl, patterns, wait)
    found = [i for i in seen if any(matches(i, p) for p in patterns)]
    refuse_duplicates(found)
    return sorted(found, key=lambda i: i.name()), seen
