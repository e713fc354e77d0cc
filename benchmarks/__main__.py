"""Run the speed benchmarks side by side: engine throughput, training against SB3, and scaling.

python -m benchmarks              # or: make bench
"""

from __future__ import annotations

import sys

from benchmarks import engine_throughput, scaling, training

for module in (engine_throughput, training, scaling):
    print(f"== {module.__name__}", flush=True)
    sys.argv = [module.__name__] + (["--workers", "2"] if module is training else [])
    module.main()
