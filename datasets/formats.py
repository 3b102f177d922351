"""The formats the readers take, in the words a user reads: one sentence for the commands' help
and for the error of a path no reader takes (light: every ``cil`` start imports it)."""

FORMATS = ("a .npz written by cil record-demos, a folder of CSV files with labels.csv, a UEA/UCR .ts file, "
           "or a ROS 2 bag (.mcap, or its folder with metadata.yaml) with --labels (docs/datasets.md)")
