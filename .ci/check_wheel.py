"""The wheel holds LICENSE, py.typed, no compiled kernel caches, and a long description that
renders on a package index (Markdown, no relative links or images)."""

import re
import sys
import zipfile

wheel = sys.argv[1]
with zipfile.ZipFile(wheel) as archive:
    names = archive.namelist()
    metadata_name = next(n for n in names if n.endswith(".dist-info/METADATA"))
    metadata = archive.read(metadata_name).decode("utf-8")
problems = []
if not any(n.endswith(".dist-info/licenses/LICENSE") or n.endswith(".dist-info/LICENSE")
           for n in names):
    problems.append("no LICENSE in the wheel")
if "obscurance/py.typed" not in names:
    problems.append("no py.typed")
if any(n.endswith((".nbi", ".nbc")) for n in names):
    problems.append("compiled kernel caches in the wheel")
if "Description-Content-Type: text/markdown" not in metadata:
    problems.append("the long description is not declared Markdown")
header, _, description = metadata.partition("\n\n")
if len(description) < 200:
    problems.append("no long description")
for target in re.findall(r"\]\(([^)]+)\)", description):
    if not re.match(r"https?://", target):
        problems.append(f"a relative link or image in the long description: {target}")
if "License-Expression: MIT" not in header:
    problems.append("no License-Expression: MIT")
if problems:
    sys.exit("wheel: " + "; ".join(problems))
print(f"wheel ok: {wheel} ({len(names)} files, long description {len(description)} chars)")
