"""``python bench/bench_offline.py ARGS`` = ``python -m hydro_iso.bench.offline ARGS``."""

from hydro_iso.bench.offline import main

if __name__ == "__main__":
    raise SystemExit(main())
