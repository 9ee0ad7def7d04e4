"""Progress lines while the batch runs, and its summary: a table on
stdout, ``summary.json`` and ``summary.csv`` in the output folder.  File
names that are not UTF-8 are written with ``\\xNN`` escapes."""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time

import numpy as np

from .options import SUMMARY_NAME
from .outputs import atomic_output, remove_all
from .reading import in_blender_binary

#: Columns of summary.csv, in order (the masking ones only with --masking).
SUMMARY_COLUMNS = (
    "file",
    "object",
    "status",
    "vertices",
    "faces",
    "seconds",
    "min",
    "median",
    "max",
    "rough_share",
    "message",
    "reader",
    "read_seconds",
    "roughness_seconds",
    "write_seconds",
    "backend",
    "threads",
)
MASKING_COLUMNS = ("hausdorff_rough", "hausdorff_smooth", "msdm2_rough", "msdm2_smooth")


def _fmt_seconds(s):
    if s is None or not math.isfinite(s):
        return "?"
    s = max(0.0, s)
    if s < 60:
        return "%.0f s" % s if s >= 10 else "%.1f s" % s
    m, s = divmod(int(round(s)), 60)
    if m < 60:
        return "%d min %02d s" % (m, s)
    h, m = divmod(m, 60)
    return "%d h %02d min" % (h, m)


def _fmt_value(v):
    if v is None or v == "":
        return "-"
    if isinstance(v, float):
        return "%.4g" % v
    return str(v)


class Progress:
    """Per-file progress lines with an estimate of the time left, from the
    bytes done so far (file sizes are known before reading)."""

    def __init__(self, jobs, stream=None, quiet=False):
        self.total = len(jobs)
        self.total_bytes = sum(self.weight(j) for j in jobs) or 1
        self.done = 0
        self.done_bytes = 0
        self.t0 = time.perf_counter()
        self.stream = stream or sys.stdout
        self.quiet = quiet
        self.width = len(str(self.total))

    #: A fixed cost per file, in bytes, so that a tiny (or broken) first
    #: file does not make the estimate explode.
    PER_FILE_BYTES = 64 * 1024

    @classmethod
    def weight(cls, job):
        return max(job.size, 0) + cls.PER_FILE_BYTES

    def file_done(self, job, rows):
        self.done += 1
        self.done_bytes += self.weight(job)
        if self.quiet:
            return
        elapsed = time.perf_counter() - self.t0
        left = self.total_bytes - self.done_bytes
        eta = elapsed / self.done_bytes * left if self.done_bytes else float("nan")
        for row in rows:
            what = job.display + (":" + row["object"] if row.get("object") else "")
            if row.get("status") == "ok":
                share = row.get("rough_share")
                detail = "%s vertices, %.2f s, roughness %s / %s / %s%s" % (
                    format(row.get("vertices", 0), ","),
                    row.get("seconds", 0.0),
                    _fmt_value(row.get("min")),
                    _fmt_value(row.get("median")),
                    _fmt_value(row.get("max")),
                    ", rough %.1f%%" % (100 * share) if share is not None else "",
                )
            else:
                detail = row.get("message", "")
            status = row.get("status", "?")
            line = "[%*d/%d] %-7s %s: %s" % (self.width, self.done, self.total, status, what, detail)
            if row.get("status") == "ok" and row.get("message"):
                line += "  (%s)" % row["message"]
            self.stream.write(line + "\n")
        self.stream.write(
            "%*s elapsed %s, about %s left\n"
            % (2 * self.width + 3, "", _fmt_seconds(elapsed), "0 s" if left <= 0 else _fmt_seconds(eta))
        )
        self.stream.flush()


def _row_values(row, columns):
    out = []
    for c in columns:
        v = row.get(c, "")
        if v is None:
            v = ""
        elif isinstance(v, float):
            v = repr(v) if math.isfinite(v) else ""
        out.append(v)
    return out


def format_table(rows, masking=False):
    """The summary as a text table."""
    cols = [
        ("file", "file"),
        ("vertices", "vertices"),
        ("seconds", "seconds"),
        ("min", "min R"),
        ("median", "median R"),
        ("max", "max R"),
        ("rough_share", "rough %"),
        ("status", "status"),
    ]
    if masking:
        cols[-1:-1] = [("msdm2_rough", "MSDM2 rough"), ("msdm2_smooth", "MSDM2 smooth")]
    table = [[title for _, title in cols]]
    for row in rows:
        line = []
        for key, _ in cols:
            v = row.get(key)
            if key == "file":
                v = row.get("file", "") + (":" + row["object"] if row.get("object") else "")
            elif key == "vertices":
                v = format(v, ",") if isinstance(v, int) else "-"
            elif key == "seconds":
                v = "%.2f" % v if isinstance(v, (int, float)) else "-"
            elif key == "rough_share":
                v = "%.1f" % (100 * v) if isinstance(v, (int, float)) else "-"
            else:
                v = _fmt_value(v)
            line.append(v)
        table.append(line)
    widths = [max(len(r[i]) for r in table) for i in range(len(cols))]
    right = {"vertices", "seconds", "min", "median", "max", "rough_share", "msdm2_rough", "msdm2_smooth"}
    lines = []
    for k, r in enumerate(table):
        cells = [(c.rjust(w) if cols[i][0] in right else c.ljust(w)) for i, (c, w) in enumerate(zip(r, widths))]
        lines.append("  ".join(cells).rstrip())
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def write_summary(opts, rows, info):
    """summary.json and summary.csv in the output folder (atomically)."""
    os.makedirs(opts.output_dir, exist_ok=True)
    columns = list(SUMMARY_COLUMNS) + (list(MASKING_COLUMNS) if opts.masking else [])
    json_path = os.path.abspath(os.path.join(opts.output_dir, SUMMARY_NAME + ".json"))
    csv_path = os.path.abspath(os.path.join(opts.output_dir, SUMMARY_NAME + ".csv"))
    clean_rows = [{c: row.get(c) for c in columns} for row in rows]
    doc = dict(info)
    doc["rows"] = clean_rows
    current = json_path
    try:
        with atomic_output(json_path) as tmp:
            with open(tmp, "w", encoding="utf-8", errors="backslashreplace") as f:
                json.dump(doc, f, indent=2, allow_nan=False, default=_json_default)
        current = csv_path
        with atomic_output(csv_path) as tmp:
            with open(tmp, "w", newline="", encoding="utf-8", errors="backslashreplace") as f:
                w = csv.writer(f)
                w.writerow(columns)
                for row in rows:
                    w.writerow(_row_values(row, columns))
    except OSError as exc:
        # Neither file may describe another run than this one: an earlier
        # run's summary.csv beside this run's summary.json would.
        remove_all([json_path, csv_path])
        exc.filename = current  # the temporary's name would say nothing
        raise
    return json_path, csv_path


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    return str(o)


def environment_info():
    bpy = sys.modules.get("bpy")
    if bpy is None:
        return {"python": sys.version.split()[0], "numpy": np.__version__, "blender": None, "mode": "python"}
    return {
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "blender": bpy.app.version_string,
        "mode": "blender" if in_blender_binary() else "bpy-module",
    }
