"""Run every benchmark module (``make bench``); ``python -m benchmarks NAME ...`` runs some."""

import importlib
import pkgutil
import sys
import time

import benchmarks


def main(argv: list[str]) -> int:
    names = argv or sorted(m.name for m in pkgutil.iter_modules(benchmarks.__path__) if not m.name.startswith("_"))
    for name in names:
        t0 = time.perf_counter()
        print(f"== benchmarks.{name}", flush=True)
        sys.argv = [f"benchmarks.{name}"]  # each benchmark parses its own options: defaults here
        importlib.import_module(f"benchmarks.{name}").main()
        print(f"== benchmarks.{name} done in {time.perf_counter() - t0:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
