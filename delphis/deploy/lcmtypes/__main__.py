"""Regenerate the committed LCM classes: ``python -m delphis.deploy.lcmtypes``."""

import shutil
import sys
import tempfile
from pathlib import Path

from delphis.deploy.lcmtypes import HERE, PACKAGE, generate


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        files = generate(Path(tmp))
        target = HERE / PACKAGE
        if target.exists():
            shutil.rmtree(target)
        shutil.copytree(Path(tmp) / PACKAGE, target)
    print(f"regenerated {len(files)} files in {target}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
