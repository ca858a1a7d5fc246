"""Write progress.csv files again with 7 significant digits (integers and text kept): committed runs' logs at
half the size (results/README.md, "Size budget"). The trainer itself writes full precision. ``--every N`` also
keeps only every N-th iteration (and the first and the last): for the two 8000-iteration paper-budget logs, whose
full rows stay in git history (docs/history.md, "Superseded result sets").

    python experiments/round_progress.py FILE [FILE ...] [--every N]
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
    ap.add_argument("--every", type=int, default=1, help="keep every N-th row (and the first and the last)")
    args = ap.parse_args()
    for path in args.files:
        with open(path) as f:
            header, *rows = list(csv.reader(f))
        kept = [r for i, r in enumerate(rows) if i % args.every == args.every - 1 or i in (0, len(rows) - 1)]
        with open(path, "w", newline="") as f:
            csv.writer(f, lineterminator="\n").writerows([header] + [[short(v) for v in r] for r in kept])


if __name__ == "__main__":
    main()
