"""Run the speed benchmarks side by side: engine throughput, training against SB3, gradient steps
against bare torch, and scaling.

python -m benchmarks              # or: make bench
"""

from __future__ import annotations

import sys

from benchmarks import engine_throughput, gradient_steps, scaling, training

for module in (engine_throughput, training, gradient_steps, scaling):
    print(f"== {module.__name__}", flush=True)
    sys.argv = [module.__name__] + (["--workers", "2"] if module is training else [])
    module.main()
