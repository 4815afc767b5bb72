"""Which contract failures are known and owned while issue 11 is being fixed.

:data:`PENDING` is the one place to flip after a merge: remove the helper's name once its branch
is on main. While an owner is pending, the corpus cases it owns are ``xfail(strict=True)``
(``test_corpus.py``) and a fuzz example whose only broken clauses match that owner's
:data:`KNOWN` causes is not counted as a failure (the long profile, ``FUZZ_KNOWN=0``, counts it).
Everything else the fuzzer finds fails the test.
"""

from __future__ import annotations

import os
import re

#: Owners whose branches are not merged yet (issue 11).
PENDING: set[str] = set()  # every branch of issue 11 is merged into main

#: ``(owner, regex on "broken clause || argv")`` of the causes the issue (or FUZZ_FINDINGS.md)
#: already lists.
KNOWN: list[tuple[str, str]] = [
    # SOC leaves its window with exit 0 (issue: Wrong results 1)
    ("window", r"SOC \S+ below soc_min|window violations with exit 0|--csv line \d+: soc "),
    # sizes without a budget, ZeroDivision, overflow (issue: Crashes 1-3)
    ("limits", r"MemoryError|FuzzTimeout|ZeroDivisionError|OverflowError"),
    ("limits", r"Maximum allowed size exceeded.*\|\|.*--(duration|dt)"),
    # nan Wh/mi on a standstill cycle, nonsense speeds (issue: Wrong results 4)
    ("limits", r"text output has 'nan'.*|JSON \$\.\w*wh_per_\w+ = null"),
    # F3: no fuel burnt -> inf mpg / null mpg (FUZZ_FINDINGS.md)
    ("window", r"text output has 'inf'|JSON \$\.(\w+\.)?(mpg|nec_fraction_\w+|fuel_ratio) = null"),
    # F4: CR-only line endings in a cycle CSV -> _csv.Error
    ("messages", r"crash: Error: new-line character seen in unquoted field"),
    # outputs left behind by a failed run, written after the work (issue: Security and files)
    (
        "files",
        r"exit 2 but files changed: .*(out\.png|o\.pdf|o\.svg|out\.csv|o\.json|o\.fmu|o\.txt|/o')",
    ),
]


def known_owner(found: list[str], argv: list[str]) -> str | None:
    """The pending owner whose known causes explain every clause in ``found`` (else None)."""
    if os.environ.get("FUZZ_KNOWN", "1") == "0" or not found:
        return None
    owners = set()
    for clause in found:
        text = f"{clause} || {' '.join(argv)}"
        match = [o for o, rx in KNOWN if o in PENDING and re.search(rx, text)]
        if not match:
            return None
        owners.add(match[0])
    return ",".join(sorted(owners))
