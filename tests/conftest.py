import os
import sys

# The tests run 8 OpenMP threads on 2-core machines: let idle threads sleep
# instead of spinning (speed only; results are bitwise the same either way).
# Must be set before the extension loads libgomp.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
sys.path.insert(0, os.path.dirname(__file__))
