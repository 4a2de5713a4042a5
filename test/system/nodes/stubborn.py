"""Test process that ignores SIGINT (and SIGTERM with ``--ignore-term``): escalation tests."""

import signal
import sys
import time

signal.signal(signal.SIGINT, signal.SIG_IGN)
if "--ignore-term" in sys.argv:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
print("stubborn ready", flush=True)
while True:
    time.sleep(0.05)
