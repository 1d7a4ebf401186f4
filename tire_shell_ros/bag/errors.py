"""Exceptions of the bag layer: one base class the node and the CLI can catch."""


class BagError(Exception):
    """Any failure to read or write a bag; the message names the file."""


class BagExistsError(BagError):
    """The output bag folder exists and overwrite was not requested."""


class BagWriteError(BagError):
    """Writing failed (e.g. disk full); what was written before stays readable."""


class BagFormatError(BagError):
    """A file is not a readable MCAP / rosbag2 bag."""


class BagPathError(BagFormatError):
    """A bag names a file outside its folder (absolute, ``..``, a link leaving it): refused."""


class BagLimitError(BagFormatError):
    """A bag exceeds a limit of its reader (e.g. a chunk's size); raising the limit reads it."""
