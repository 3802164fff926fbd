"""Every ```python block of README.md and docs/*.md runs, in order, one fresh Python process per page.

Blocks of one page share a namespace, as a reader typing them in order would. A block that must
raise is marked by an HTML comment on the line before its fence, ``<!-- raises: Name -->`` or
``<!-- raises: Name: text -->``; the runner checks that it raises an exception of class ``Name``
(or a subclass) whose message contains ``text``. A comment ``# prints: text`` in a block asks that
the block's printed output contain ``text``, so figures quoted beside the code are the ones it prints.
A page runs in its own process with JAX's default
settings (float32 unless the page itself turns x64 on), as a new user would run it.
"""

import contextlib
import io
import json
import os
import re
import subprocess
import sys
import time
import traceback
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```python\s*$")
RAISES = re.compile(r"^<!--\s*raises:\s*(\w+)(?::\s*(.*?))?\s*-->$")
PRINTS = re.compile(r"#\s*prints:\s*(.*?)\s*$", re.MULTILINE)


def blocks(path: Path) -> list[dict]:
    """The ```python blocks of a page: ``line`` (1-based, of the fence), ``code``, ``raises``, ``match``."""
    lines = path.read_text().splitlines()
    found, i = [], 0
    while i < len(lines):
        if FENCE.match(lines[i]):
            end = next((j for j in range(i + 1, len(lines)) if lines[j].rstrip() == "```"), None)
            if end is None:
                raise ValueError(f"{path.name}:{i + 1}: ```python block never closed")
            before = next((lines[j].strip() for j in range(i - 1, -1, -1) if lines[j].strip()), "")
            mark = RAISES.match(before)
            found.append(
                {
                    "line": i + 1,
                    "code": "\n".join(lines[i + 1 : end]),
                    "raises": mark and mark.group(1),
                    "match": mark and (mark.group(2) or ""),
                }
            )
            i = end
        i += 1
    return found


def run_page(path: Path) -> list[dict]:
    """Execute the blocks of ``path`` in order in one namespace; per block ``ok``, ``error``, ``stdout``, ``seconds``."""
    namespace: dict = {"__name__": "__docs__"}
    outcomes = []
    for b in blocks(path):
        start, error, out = time.perf_counter(), None, io.StringIO()
        try:
            with contextlib.redirect_stdout(out):
                exec(compile(b["code"], f"{path.name}:{b['line']}", "exec"), namespace)  # noqa: S102 - running the page is the point
            if b["raises"]:
                error = f"expected {b['raises']}, nothing was raised"
            missing = [text for text in PRINTS.findall(b["code"]) if text not in out.getvalue()]
            if missing:
                error = f"printed {out.getvalue()!r}, which lacks {missing}"
        except Exception as e:  # noqa: BLE001 - every failure of a block is reported
            names = {c.__name__ for c in type(e).__mro__}
            if not b["raises"]:
                error = traceback.format_exc(limit=-3)
            elif b["raises"] not in names or b["match"] not in str(e):
                error = f"expected {b['raises']}: {b['match']!r}, got {type(e).__name__}: {e}"
        outcomes.append(
            {
                "line": b["line"],
                "ok": error is None,
                "error": error,
                "stdout": out.getvalue(),
                "seconds": round(time.perf_counter() - start, 2),
            }
        )
    return outcomes


def test_marks_are_read(tmp_path):
    page = tmp_path / "probe.md"
    page.write_text(
        "a\n<!-- raises: ValueError: bad -->\n\n```python\nx = 1\nraise ValueError('bad x')\n```\n"
        "```python\nprint(x + 1)  # prints: 2\n```\n```python\nprint(x)  # prints: 3\n```\n"
    )
    got = blocks(page)
    assert [(b["line"], b["raises"], b["match"]) for b in got] == [(4, "ValueError", "bad"), (8, None, None), (11, None, None)]
    assert [o["ok"] for o in run_page(page)] == [True, True, False]


@pytest.mark.slow
@pytest.mark.parametrize("page", [p for p in PAGES if blocks(p)], ids=lambda p: p.name)
def test_page_runs(page, tmp_path, user_environ):
    env = user_environ(MPLBACKEND="Agg", PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    env.pop("JAX_ENABLE_X64", None)
    done = subprocess.run(
        [sys.executable, __file__, str(page)], check=False, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-3000:]
    outcomes = json.loads(done.stdout.splitlines()[-1])
    assert len(outcomes) == len(blocks(page))
    failed = [f"{page.name}:{o['line']}: {o['error']}" for o in outcomes if not o["ok"]]
    assert not failed, "\n\n".join(failed)


if __name__ == "__main__":
    sys.stdout.flush()
    result = run_page(Path(sys.argv[1]))
    print("\n" + json.dumps(result))
