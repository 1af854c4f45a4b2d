"""``python bench/bench_recorder.py ARGS`` = ``python -m hydro_iso.bench.recorder ARGS``."""

from hydro_iso.bench.recorder import main

if __name__ == "__main__":
    raise SystemExit(main())
