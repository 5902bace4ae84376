"""Run logs: one MCAP topic per stream with protobuf schemas inside the file.

``LogWriter`` writes (``write_steps`` N control steps at a time, ``finish``),
``read_log`` returns a :class:`RunLog` of numpy arrays (all of it, or some topics,
a time window, every k-th sample), ``iter_log`` the same in time-aligned pieces,
``open_log`` the metadata without the data. Any MCAP tool (Foxglove, ``mcap``
with ``mcap_protobuf.decoder.DecoderFactory``) decodes the files alone.
"""

from umsnn_mj.log.reader import EmptyWindowError, LogFile, iter_log, open_log, read_log
from umsnn_mj.log.schema import TOPICS, RunLog
from umsnn_mj.log.writer import LogWriter

__all__ = ["TOPICS", "EmptyWindowError", "LogFile", "LogWriter", "RunLog", "iter_log", "open_log", "read_log"]
