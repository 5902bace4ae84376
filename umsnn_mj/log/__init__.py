"""Run logs: one MCAP topic per stream with protobuf schemas inside the file.

``LogWriter`` writes (``write_steps`` N control steps at a time, ``finish``),
``read_log`` returns a :class:`RunLog` of numpy arrays. Any MCAP tool (Foxglove,
``mcap`` with ``mcap_protobuf.decoder.DecoderFactory``) decodes the files alone.
"""

from umsnn_mj.log.reader import EmptyWindowError, LogFile, iter_log, open_log, read_log
from umsnn_mj.log.schema import TOPICS, RunLog
from umsnn_mj.log.writer import LogWriter

__all__ = ["TOPICS", "EmptyWindowError", "LogFile", "LogWriter", "RunLog", "iter_log", "open_log", "read_log"]
