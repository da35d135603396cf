"""The robot of a bag: the ``/robot_description`` URDF text and what ``metadata.yaml`` says of it.

``sim_plant`` publishes the URDF text of its arm once, latched (std_msgs/String, reliable,
TRANSIENT_LOCAL, depth 1), on :data:`TOPIC`. The recorder records that message like any other
and names the robot in ``metadata.yaml`` ``custom_data`` (:func:`custom_data`):

- ``robot_name`` -- the ``name`` attribute of the URDF's ``<robot>`` element;
- ``robot_description_sha256`` -- SHA-256 of the UTF-8 text, hex;
- ``robot_description_bytes`` -- its length in bytes.

``compare`` and ``replay --rerun-law`` rebuild the model from the recorded text with
:func:`adaptive_control.config.robot.model_from_description` (no URDF file needed). A bag whose
``/robot_description`` message is lost but whose ``metadata.yaml`` names a shipped arm by its
hash gets the shipped text back (:func:`shipped_text_by_sha256`).
"""
from __future__ import annotations

import hashlib
from xml.etree import ElementTree

from ..config.robot import model_from_description
from ..robots.reyes_kelly import ReyesKelly
from ..robots import SHIPPED_URDFS, shipped_urdf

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
    digest = str(digest).strip().lower()
    for name in SHIPPED_URDFS:
        text = shipped_urdf(name).read_text()
        if sha256(text) == digest:
            return name, text
    return None


def description_text(texts: list[str], custom: dict, topic: str = TOPIC):
    """Return ``(text, source, notes)``: the URDF text of a bag's robot, or ``text = None``.

    ``texts`` are the bag's ``/robot_description`` texts (:func:`texts_of`), ``custom`` its
    ``metadata.yaml`` ``custom_data``. In order: the first recorded text; the shipped URDF
    whose hash ``custom`` names; none (bags recorded before the plant published its
    description). ``source`` says which, ``notes`` what is odd (several texts, a hash that
    does not match the text).

    Raises
    ------
    ValueError
        ``custom`` names the robot by a hash that is no shipped URDF and the bag has no text
        (its model cannot be rebuilt).
    """
    notes: list[str] = []
    want = str(custom.get(SHA_KEY, '')).strip().lower()
    if texts:
        if len(texts) > 1:
            notes.append(f'{topic}: {len(texts)} different URDF texts; the first one is the '
                         'robot')
        if want and want != sha256(texts[0]):
            notes.append(f'{topic}: the recorded URDF does not hash to metadata.yaml '
                         f'{SHA_KEY} {want}')
        return texts[0], f'{topic} in the bag', notes
    if not want:
        return None, f'no {topic} in the bag', notes
    found = shipped_text_by_sha256(want)
    if found is None:
        raise ValueError(f'no {topic} message, and metadata.yaml names the robot '
                         f'{custom.get(NAME_KEY) or "(unnamed)"} by a {SHA_KEY} '
                         f'({want[:12]}...) that is no shipped URDF: its model cannot be '
                         'rebuilt')
    notes.append(f'{topic}: not in the bag; the robot is the shipped {found[0]} URDF named '
                 f'by metadata.yaml {SHA_KEY}')
    return found[1], f'metadata.yaml {SHA_KEY}: the shipped {found[0]} URDF', notes


def resolve_model(texts: list[str], custom: dict, params: dict, topic: str = TOPIC):
    """Return ``(model, source, notes)``: the robot model of a bag.

    The text of :func:`description_text` through
    :func:`~adaptive_control.config.robot.model_from_description` with the flat parameters
    ``params``; without a text, the paper's two-link arm of ``params``
    (``ReyesKelly.from_params``), as for bags recorded before the description.

    Raises
    ------
    ValueError
        The text does not make a model, or see :func:`description_text`; the message names
        the topic.
    """
    text, source, notes = description_text(texts, custom, topic)
    if text is None:
        try:
            model = ReyesKelly.from_params(params)
        except ValueError as exc:
            raise ValueError(f'no {topic} in the bag, and the parameters do not make the '
                             f'two-link arm: {exc}') from None
        return model, f'the parameters: the two-link arm, no {topic} in the bag', notes
    try:
        return model_from_description(text, params), source, notes
    except (ValueError, RuntimeError) as exc:
        raise ValueError(f'{source}: cannot build the robot model: {exc}') from None


def texts_of(messages) -> list[str]:
    """Return the distinct texts of decoded ``std_msgs/String`` messages, in order."""
    return list(dict.fromkeys(str(m.data) for m in messages))


__all__ = ['BYTES_KEY', 'NAME_KEY', 'SHA_KEY', 'TOPIC', 'TYPE', 'custom_data', 'description_text',
           'resolve_model', 'robot_name', 'sha256', 'shipped_text_by_sha256', 'texts_of']
