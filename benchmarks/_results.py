"""Write one benchmark's section of ``benchmarks/RESULTS.md`` in place.

Each benchmark owns the text between ``<!-- BEGIN name -->`` and ``<!-- END name -->``;
running it again replaces only that section.
"""

from __future__ import annotations

import os
import platform
import re
import time
from pathlib import Path

RESULTS = Path(__file__).with_name("RESULTS.md")
HEADER = "# Benchmark results\n\nMeasured by the scripts in this folder; each section is rewritten by its script.\n"


def machine_line() -> str:
    """One line naming the machine and the date of a measurement."""
    return (f"_Measured {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} on "
            f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}._")


def load_average() -> str:
    """The 1, 5 and 15 minute load averages, as ``"1.2 / 1.4 / 1.6"``."""
    return " / ".join(f"{x:.1f}" for x in os.getloadavg())


def measured_line(load_before: str) -> str:
    """:func:`machine_line` with the load averages before (``load_before``) and after the run."""
    return machine_line() + f" Load average before: {load_before}, after: {load_average()}."


def write_section(name: str, markdown: str) -> None:
    """Replace (or append) the section ``name`` of RESULTS.md with ``markdown``."""
    text = RESULTS.read_text() if RESULTS.exists() else HEADER
    block = f"<!-- BEGIN {name} -->\n{markdown.rstrip()}\n<!-- END {name} -->"
    pattern = re.compile(rf"<!-- BEGIN {re.escape(name)} -->.*?<!-- END {re.escape(name)} -->", re.S)
    if pattern.search(text):
        text = pattern.sub(lambda _: block, text)
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    tmp = RESULTS.with_suffix(".md.tmp")
    tmp.write_text(text)
    os.replace(tmp, RESULTS)
