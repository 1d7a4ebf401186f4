"""MCAP bags in rosbag2's layout: writer, reader, schemas, metadata.yaml, repair (no DDS)."""

from tire_shell_ros.bag.errors import BagError, BagExistsError, BagFormatError, BagWriteError
from tire_shell_ros.bag.reader import BagMessage, BagReader, TopicInfo
from tire_shell_ros.bag.schemas import ros_schema_text, type_hash
from tire_shell_ros.bag.writer import BagWriter

__all__ = [
    'BagError', 'BagExistsError', 'BagFormatError', 'BagMessage', 'BagReader', 'BagWriteError',
    'BagWriter', 'TopicInfo', 'ros_schema_text', 'type_hash',
]
