"""pytest plugin: record every ``import_ex`` call's inputs (text, source, field) for
:mod:`benchmarks.behaviour_dump` (``$BEHAVIOUR_DUMP_DIR/ex_inputs.pkl``, default ``/tmp/behaviour_ref``)."""

import os
import pickle
from pathlib import Path

import shared.formats.ex_reader as _m

CALLS = []
_orig = _m.import_ex


def _wrapped(text, source="EX", field=None):
    CALLS.append((text, source, field))
    return _orig(text, source, field)


_m.import_ex = _wrapped


def pytest_sessionfinish(session, exitstatus):
    seen, uniq = set(), []
    for c in CALLS:
        if c not in seen:
            seen.add(c)
            uniq.append(c)
    out = Path(os.environ.get("BEHAVIOUR_DUMP_DIR", "/tmp/behaviour_ref"))
    out.mkdir(parents=True, exist_ok=True)
    (out / "ex_inputs.pkl").write_bytes(pickle.dumps(uniq))
    print(f"\nrecorded {len(uniq)} distinct import_ex inputs")
