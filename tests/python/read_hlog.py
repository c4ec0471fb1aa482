"""Reads an HdrHistogram interval log with python-hdrh's HistogramLogReader (the reader of
the format HdrHistogram's HistogramLogWriter writes): intervals, tags, counts and p50s."""
import json
import sys

from hdrh.log import HistogramLogReader
from hdrh.histogram import HdrHistogram

reader = HistogramLogReader(sys.argv[1], HdrHistogram(1, 60 * 1000 * 1000 * 1000, 3))
tags = {}
while True:
    h = reader.get_next_interval_histogram()
    if h is None:
        break
    t = tags.setdefault(h.get_tag() or "", {"intervals": 0, "count": 0, "p50_ns": []})
    t["intervals"] += 1
    t["count"] += h.get_total_count()
    t["p50_ns"].append(h.get_value_at_percentile(50))
json.dump({"tags": tags, "base_time_s": reader.base_time_sec, "start_time_s": reader.observed_start_time}, sys.stdout)
