"""The Python class of a ROS message type named as the graph and the bags name it."""

import importlib

from tire_shell_ros.bag import BagError
from tire_shell_ros.bag.schemas import split_type_name


class MessageTypeError(LookupError):
    """A type name that is not one, or whose package or message is not installed here."""


def message_class(type_name):
    """
    Import the Python class of a ROS message type.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type`` (as the graph and rosbag2 metadata give it) or ``pkg/Type``.

    Raises
    ------
    MessageTypeError
        With the reason (not a type name; package or message not installed).

    """
    try:
        package, namespace, name = split_type_name(type_name)
        return getattr(importlib.import_module(f'{package}.{namespace}'), name)
    except (BagError, ImportError, AttributeError) as exc:
        raise MessageTypeError(str(exc)) from None
