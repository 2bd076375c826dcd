"""Print the mutation score of the last `mutmut run` and its surviving mutants (`make mutation`)."""

from __future__ import annotations

import collections
import subprocess
import sys
from pathlib import Path


def main() -> int:
    mutmut = Path(sys.executable).parent / "mutmut"
    out = subprocess.run([str(mutmut), "results", "--all", "true"], capture_output=True, text=True).stdout
    status: dict[str, str] = {}
    for line in out.splitlines():
        name, sep, state = line.strip().rpartition(": ")
        if sep:
            status[name] = state.strip()
    counts = collections.Counter(status.values())
    killed = counts.get("killed", 0) + counts.get("timeout", 0)
    judged = killed + counts.get("survived", 0)
    print(" ".join(f"{k}: {v}" for k, v in sorted(counts.items())))
    if judged:
        print(f"mutation score: {killed}/{judged} = {100 * killed / judged:.1f} % killed (timeouts count as killed)")
    survivors = sorted(n for n, s in status.items() if s == "survived")
    if survivors:
        print("surviving mutants (mutmut show NAME):")
        for name in survivors:
            print(f"  {name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
