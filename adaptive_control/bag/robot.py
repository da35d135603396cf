"""The robot of a bag: the ``/robot_description`` URDF text and what ``metadata.yaml`` says of it.

``sim_plant`` publishes the URDF text of its arm once, latched (std_msgs/String, reliable,
TRANSIENT_LOCAL, depth 1), on :data:`TOPIC`. The recorder records that message like any other
and names the robot in ``metadata.yaml`` ``custom_data`` (:func:`custom_data`):

- ``robot_name`` -- the ``name`` attribute of the URDF's ``<robot>`` element;
- ``robot_description_sha256`` -- SHA-256 of the UTF-8 text, hex;
- ``robot_description_bytes`` -- its length in bytes.

``compare`` and ``replay --rerun-law`` rebuild the model from the recorded text with
:func:`adaptive_control.robots.model_from_description` (no URDF file needed). A bag whose
``/robot_description`` message is lost but whose ``metadata.yaml`` names a shipped arm by its
hash gets the shipped text back (:func:`shipped_text_by_sha256`).
"""
from __future__ import annotations

import hashlib
from xml.etree import ElementTree

#: Topic of the URDF text (the robot_state_publisher convention).
TOPIC = '/robot_description'
#: Its message type.
TYPE = 'std_msgs/msg/String'
#: ``custom_data`` keys.
NAME_KEY = 'robot_name'
SHA_KEY = 'robot_description_sha256'
BYTES_KEY = 'robot_description_bytes'


def sha256(text: str) -> str:
    """Return the hex SHA-256 of ``text`` (UTF-8)."""
    return hashlib.sha256(str(text).encode('utf-8')).hexdigest()


def robot_name(text: str) -> str:
    """Return the ``<robot name=...>`` of URDF ``text``, or ``''`` if it has none / is not XML."""
    try:
        root = ElementTree.fromstring(str(text))
    except ElementTree.ParseError:
        return ''
    return str(root.get('name') or '') if root.tag == 'robot' else ''


def custom_data(text: str) -> dict[str, str]:
    """``metadata.yaml`` ``custom_data`` entries naming the robot of URDF ``text``."""
    text = str(text)
    return {NAME_KEY: robot_name(text), SHA_KEY: sha256(text),
            BYTES_KEY: str(len(text.encode('utf-8')))}


def shipped_text_by_sha256(digest: str) -> tuple[str, str] | None:
    """``(name, URDF text)`` of the shipped arm whose text hashes to ``digest``, else None."""
    from ..robots import SHIPPED_URDFS, shipped_urdf
    digest = str(digest).strip().lower()
    for name in SHIPPED_URDFS:
        text = shipped_urdf(name).read_text()
        if sha256(text) == digest:
            return name, text
    return None


def texts_of(messages) -> list[str]:
    """Return the distinct texts of decoded ``std_msgs/String`` messages, in order."""
    return list(dict.fromkeys(str(m.data) for m in messages))


__all__ = ['BYTES_KEY', 'NAME_KEY', 'SHA_KEY', 'TOPIC', 'TYPE', 'custom_data', 'robot_name',
           'sha256', 'shipped_text_by_sha256', 'texts_of']
