"""Demonstrations a user brings: readers that turn their recordings into a ``DemoDataset``.

One reader per format, each in its own module, each raising ``DatasetError`` whose message names
the file (and line or entry) and the fix. ``read_dataset`` picks the reader by the path: a
``.npz`` written by ``cil record-demos``, a folder of CSV files, a UEA/UCR ``.ts`` file, or a
ROS 2 bag (``.mcap``, or a bag folder holding one).
"""

from __future__ import annotations

from cil.datasets.errors import DatasetError
from cil.datasets.read import read_dataset

__all__ = ["DatasetError", "read_dataset"]
