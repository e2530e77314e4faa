"""The KUKA RSI Ethernet configuration file: what the controller sends, what it expects back.

The controller's ``ETHERNET`` RSI object names an XML file (``C:\\KRC\\ROBOTER\\Config\\User\\
Common\\SensorInterface\\*.xml``) of this shape::

    <ROOT>
      <CONFIG>
        <IP_NUMBER>192.168.1.3</IP_NUMBER> <PORT>49152</PORT>
        <SENTYPE>ImFree</SENTYPE> <ONLYSEND>FALSE</ONLYSEND>
      </CONFIG>
      <SEND><ELEMENTS>
        <ELEMENT TAG="DEF_RIst" TYPE="DOUBLE" INDX="INTERNAL" UNIT="0" HOLDON="1"/> ...
      </ELEMENTS></SEND>
      <RECEIVE><ELEMENTS>
        <ELEMENT TAG="AK.A1" TYPE="DOUBLE" INDX="1" HOLDON="1"/> ...
      </ELEMENTS></RECEIVE>
    </ROOT>

``IP_NUMBER``/``PORT`` is the PC's address (where the controller sends), ``SENTYPE`` the ``Type``
the PC's answers carry. A tag ``NAME.ATTR`` is the attribute ``ATTR`` of the element ``<NAME>``
of a message; a tag without a dot is an element with a text value (``<Stop>0</Stop>``). The
``DEF_`` send tags stand for the controller's own elements (:data:`SEND_DEFAULTS`).

A configuration corrects either axes (``AK.A1`` .. ``AK.A6``: :attr:`RsiConfig.mode` ``"joint"``)
or the TCP pose (``RKorr.X`` .. ``RKorr.C``: ``"pose"``), never both; other receive elements
(``Stop``, ``DiO``, ...) are kept and answered with a held value.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError

__all__ = [
    "CORRECTION_ELEMENTS",
    "SEND_DEFAULTS",
    "RsiConfig",
    "RsiElement",
    "RsiTag",
    "read_rsi_config",
]

_POSE = ("X", "Y", "Z", "A", "B", "C")
_AXES = ("A1", "A2", "A3", "A4", "A5", "A6")
_EXTERNAL = ("E1", "E2", "E3", "E4", "E5", "E6")

#: ``DEF_`` send tag -> (element, attributes) of the robot's message; ``DEF_Tech.<P><n>``
#: (e.g. ``DEF_Tech.C1``) is the element ``<Tech>`` with attributes ``<P><n>1`` .. ``<P><n>10``.
SEND_DEFAULTS: dict[str, tuple[str, tuple[str, ...]]] = {
    "DEF_RIst": ("RIst", _POSE),
    "DEF_RSol": ("RSol", _POSE),
    "DEF_AIPos": ("AIPos", _AXES),
    "DEF_ASPos": ("ASPos", _AXES),
    "DEF_EIPos": ("EIPos", _EXTERNAL),
    "DEF_ESPos": ("ESPos", _EXTERNAL),
    "DEF_MACur": ("MACur", _AXES),
    "DEF_MECur": ("MECur", _EXTERNAL),
    "DEF_Delay": ("Delay", ("D",)),
}

#: correction element -> (mode, the attributes it must have)
CORRECTION_ELEMENTS: dict[str, tuple[str, tuple[str, ...]]] = {
    "AK": ("joint", _AXES),
    "RKorr": ("pose", _POSE),
}

_TYPES = ("DOUBLE", "LONG", "BOOL", "STRING")


@dataclass(frozen=True)
class RsiTag:
    """One ``<ELEMENT>`` of the file.

    Attributes:
        tag: as written (``"DEF_RIst"``, ``"RKorr.X"``, ``"Stop"``).
        type: ``DOUBLE``, ``LONG``, ``BOOL`` or ``STRING``.
        index: ``INDX`` (``"INTERNAL"`` or the channel's number, as written).
        holdon: ``HOLDON="1"``: the controller keeps the last value when an answer lacks it.
    """

    tag: str
    type: str
    index: str = ""
    holdon: bool = False

    @property
    def element(self) -> str:
        """The message element (``"RKorr"`` of ``"RKorr.X"``; ``DEF_`` tags: see
        :data:`SEND_DEFAULTS`)."""
        if self.tag in SEND_DEFAULTS:
            return SEND_DEFAULTS[self.tag][0]
        if self.tag.startswith("DEF_Tech."):
            return "Tech"
        return self.tag.partition(".")[0]

    @property
    def attributes(self) -> tuple[str, ...]:
        """The element's attributes this tag stands for; ``()`` for a text element."""
        if self.tag in SEND_DEFAULTS:
            return SEND_DEFAULTS[self.tag][1]
        if self.tag.startswith("DEF_Tech."):
            channel = self.tag.partition(".")[2]
            return tuple(f"{channel}{k}" for k in range(1, 11))
        attribute = self.tag.partition(".")[2]
        return (attribute,) if attribute else ()


@dataclass(frozen=True)
class RsiElement:
    """The tags of one message element, grouped: ``<AK A1=.. A6=../>`` or ``<Stop>0</Stop>``.

    Attributes:
        name: the element (``"AK"``, ``"RKorr"``, ``"Stop"``, ``"RIst"``).
        attributes: its attributes in file order; ``()`` when its value is its text.
        type: the type of its (first) tag.
    """

    name: str
    attributes: tuple[str, ...]
    type: str


def _group(tags: tuple[RsiTag, ...]) -> tuple[RsiElement, ...]:
    order: list[str] = []
    attributes: dict[str, list[str]] = {}
    types: dict[str, str] = {}
    for t in tags:
        if t.element not in attributes:
            order.append(t.element)
            attributes[t.element], types[t.element] = [], t.type
        attributes[t.element] += [a for a in t.attributes if a not in attributes[t.element]]
    return tuple(RsiElement(n, tuple(attributes[n]), types[n]) for n in order)


@dataclass(frozen=True)
class RsiConfig:
    """A parsed RSI Ethernet configuration (checked on construction).

    Attributes:
        sentype: ``SENTYPE``, the ``Type`` of the PC's ``<Sen>`` answers.
        ip: ``IP_NUMBER``, the PC's address the controller sends to.
        port: ``PORT``, the PC's UDP port.
        send: the controller's ``SEND`` tags, in file order.
        receive: the ``RECEIVE`` tags the PC answers, in file order.
        only_send: ``ONLYSEND``: the controller expects no answer (refused: nothing to correct).
        path: the file it was read from (named by errors), or None.
    """

    sentype: str
    ip: str
    port: int
    send: tuple[RsiTag, ...]
    receive: tuple[RsiTag, ...]
    only_send: bool = False
    path: str | None = None

    def __post_init__(self) -> None:
        if not self.sentype:
            raise self._error("SENTYPE is empty: the answers' Type must be named", "SENTYPE")
        if not 0 < self.port <= 65535:
            raise self._error("PORT must be a UDP port 1..65535", "PORT", self.port)
        if self.only_send:
            raise self._error(
                "ONLYSEND is TRUE: the controller expects no answer, so nothing can be corrected",
                "ONLYSEND",
            )
        for where, tags in (("SEND", self.send), ("RECEIVE", self.receive)):
            seen: set[str] = set()
            for t in tags:
                if t.tag in seen:
                    raise self._error(f"{where} lists tag {t.tag!r} twice", t.tag)
                seen.add(t.tag)
                if t.type not in _TYPES:
                    raise self._error(
                        f"{where} tag {t.tag!r} has TYPE {t.type!r}; use one of "
                        f"{', '.join(_TYPES)}",
                        t.tag,
                        t.type,
                    )
        for t in self.send:
            known = t.tag in SEND_DEFAULTS or t.tag.startswith("DEF_Tech.") and len(t.tag) > 9
            if t.tag.startswith("DEF_") and not known:
                raise self._error(
                    f"unknown SEND tag {t.tag!r}; the controller's are "
                    f"{', '.join([*SEND_DEFAULTS, 'DEF_Tech.<channel>'])}",
                    t.tag,
                )
        for t in self.receive:
            if t.tag.startswith("DEF_"):
                raise self._error(f"RECEIVE tag {t.tag!r}: DEF_ tags are sent, not received", t.tag)
        self._check_mode()

    def _error(self, message: str, tag: str, value: object = None) -> InputError:
        return InputError(message, path=self.path, column=tag, value=value)

    def _check_mode(self) -> None:
        found = [e for e in self.receive_elements if e.name in CORRECTION_ELEMENTS]
        if not found:
            raise self._error(
                "RECEIVE has neither axis corrections (AK.A1..AK.A6) nor a pose correction "
                "(RKorr.X..RKorr.C)",
                "RECEIVE",
            )
        if len(found) > 1:
            raise self._error(
                "RECEIVE has both AK (axis) and RKorr (pose) corrections; keep one", "RECEIVE"
            )
        element = found[0]
        missing = [a for a in CORRECTION_ELEMENTS[element.name][1] if a not in element.attributes]
        if missing:
            raise self._error(
                f"RECEIVE element {element.name} lacks "
                f"{', '.join(f'{element.name}.{a}' for a in missing)}",
                f"{element.name}.{missing[0]}",
            )
        extra = [a for a in element.attributes if a not in CORRECTION_ELEMENTS[element.name][1]]
        if extra:
            raise self._error(
                f"RECEIVE element {element.name} has unknown tags "
                f"{', '.join(f'{element.name}.{a}' for a in extra)}",
                f"{element.name}.{extra[0]}",
            )

    @property
    def mode(self) -> str:
        """``"joint"`` (``AK`` axis corrections) or ``"pose"`` (``RKorr`` pose correction)."""
        for e in self.receive_elements:
            if e.name in CORRECTION_ELEMENTS:
                return CORRECTION_ELEMENTS[e.name][0]
        raise AssertionError("checked on construction")  # pragma: no cover

    @property
    def correction_element(self) -> str:
        """``"AK"`` or ``"RKorr"``."""
        return "AK" if self.mode == "joint" else "RKorr"

    @property
    def send_elements(self) -> tuple[RsiElement, ...]:
        """The elements of the robot's ``<Rob>`` message besides ``<IPOC>``, in file order."""
        return _group(self.send)

    @property
    def receive_elements(self) -> tuple[RsiElement, ...]:
        """The elements of the PC's ``<Sen>`` answer besides ``<IPOC>``, in file order."""
        return _group(self.receive)

    def sends(self, tag: str) -> bool:
        """Whether the controller sends ``tag`` (``"DEF_AIPos"``)."""
        return any(t.tag == tag for t in self.send)


def _text(parent: ET.Element, name: str, path: str) -> str:
    node = parent.find(name)
    if node is None or node.text is None or not node.text.strip():
        raise InputError(f"CONFIG has no {name}", path=path, column=name)
    return node.text.strip()


def _tags(root: ET.Element, where: str, path: str) -> tuple[RsiTag, ...]:
    block = root.find(f"{where}/ELEMENTS")
    if block is None:
        raise InputError(f"the file has no {where}/ELEMENTS", path=path, column=where)
    out = []
    for k, node in enumerate(block.findall("ELEMENT"), start=1):
        tag = (node.get("TAG") or "").strip()
        if not tag:
            raise InputError(f"{where} ELEMENT {k} has no TAG", path=path, column=where)
        out.append(
            RsiTag(
                tag=tag,
                type=(node.get("TYPE") or "DOUBLE").strip().upper(),
                index=(node.get("INDX") or "").strip(),
                holdon=(node.get("HOLDON") or "0").strip() == "1",
            )
        )
    return tuple(out)


def read_rsi_config(path: str | Path) -> RsiConfig:
    """Read an RSI Ethernet configuration; :class:`InputError` naming the file and the tag
    that is wrong (bad XML, a missing ``CONFIG`` entry, an unknown tag, no or two corrections).
    """
    name = str(path)
    try:
        root = ET.parse(path).getroot()
    except OSError as exc:
        raise InputError(f"cannot read the RSI configuration: {exc.strerror}", path=name) from exc
    except ET.ParseError as exc:
        line, column = exc.position
        raise InputError(
            f"not well-formed XML at line {line}, column {column + 1}", path=name, column="XML"
        ) from exc
    if root.tag != "ROOT":
        raise InputError(
            f"the root element is <{root.tag}>, not <ROOT>", path=name, column=root.tag
        )
    config = root.find("CONFIG")
    if config is None:
        raise InputError("the file has no CONFIG", path=name, column="CONFIG")
    port = _text(config, "PORT", name)
    if not port.isdigit():
        raise InputError("PORT is not a number", path=name, column="PORT", value=port)
    only_send = config.find("ONLYSEND")
    flag = (only_send.text or "").strip().upper() if only_send is not None else "FALSE"
    if flag not in ("TRUE", "FALSE"):
        raise InputError("ONLYSEND is TRUE or FALSE", path=name, column="ONLYSEND", value=flag)
    return RsiConfig(
        sentype=_text(config, "SENTYPE", name),
        ip=_text(config, "IP_NUMBER", name),
        port=int(port),
        send=_tags(root, "SEND", name),
        receive=_tags(root, "RECEIVE", name),
        only_send=flag == "TRUE",
        path=name,
    )
