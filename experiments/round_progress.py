"""Write progress.csv files again with 7 significant digits (integers and text kept): committed runs' logs at
half the size (results/README.md, "Size budget"). The trainer itself writes full precision.

    python experiments/round_progress.py FILE [FILE ...]
    git ls-files 'results/*progress.csv' | xargs python experiments/round_progress.py
"""

import argparse
import csv


def short(value: str) -> str:
    """``value`` with 7 significant digits if it is a float; integers, nan and text as they are."""
    try:
        f = float(value)
    except ValueError:
        return value
    return value if value.lstrip("-").isdigit() else f"{f:.7g}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+")
    for path in ap.parse_args().files:
        with open(path) as f:
            rows = list(csv.reader(f))
        with open(path, "w", newline="") as f:
            csv.writer(f, lineterminator="\n").writerows([rows[0]] + [[short(v) for v in r] for r in rows[1:]])


if __name__ == "__main__":
    main()
