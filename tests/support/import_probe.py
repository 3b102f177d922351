"""A module that notes which thread imported it (tests/test_runtime_agent_imports.py)."""

import threading
import time

IMPORTED_ON = threading.current_thread().name
time.sleep(0.3)  # a slow import: a loop that ran it would have stalled this long
