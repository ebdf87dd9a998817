"""Write tests/golden/checksums.json from the current code: run it (from the repository,
in the test environment: ``python tests/golden/regenerate.py``) only after a deliberate
change of a default output, and give the reason in the commit message."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import outputs  # noqa: E402


def main() -> None:
    old = outputs.load() if outputs.CHECKSUMS.exists() else {}
    new = outputs.compute_all()
    outputs.save(new)
    changed = sorted(k for k in new if old.get(k) != new[k])
    print(f"{outputs.CHECKSUMS.relative_to(outputs.REPO)}: {len(new)} outputs, "
          f"{len(changed)} changed" + "".join(f"\n  {k}" for k in changed))


if __name__ == "__main__":
    main()
