"""A writer process for the crash and concurrency tests: adds records until done (or killed).

Usage: python writer_proc.py LIBRARY_DIR TAG COUNT SEED [SHARED_NAME]
(COUNT 0 = forever; every third add merges a new grasp into SHARED_NAME, default "shared"). Prints ``ready``
once open, ``adding`` just before each ``Library.add`` (so the crash test can aim its kills inside one), then
``committed <number> <hash>`` after each commit returns, so the test can check that every reported commit
survived.
"""

import sys

import numpy as np

from library.store import Library
from library.synthetic import synthetic_grasp, synthetic_record


def main() -> None:
    root, tag, count, seed = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    shared = sys.argv[5] if len(sys.argv) > 5 else "shared"
    rng = np.random.default_rng(seed)
    lib = Library(root)
    print("ready", flush=True)
    i = 0
    while count == 0 or i < count:
        if i % 3 == 2:  # a new demonstration of the shared object: adds a grasp (merge inside the transaction)
            base = synthetic_record(shared, 0)
            rec = base.__class__(**{**base.__dict__, "grasps": (synthetic_grasp(seed * 100_000 + i),)})
        else:
            rec = synthetic_record(f"{tag}_{i}", seed * 1000 + i, n_points=int(rng.integers(100, 3000)))
        print("adding", flush=True)
        info = lib.add(rec)
        print(f"committed {info.number} {info.hash}", flush=True)
        i += 1
    lib.close()


if __name__ == "__main__":
    main()
