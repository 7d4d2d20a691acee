"""Every python example of docs/api.md runs as written (those that fly: tests/integration/test_api_fly.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.api_docs import Example, examples, run

EXAMPLES = examples()


def test_the_doc_has_its_examples() -> None:
    assert len(EXAMPLES) >= 8
    assert sum(e.flies for e in EXAMPLES) == 2  # flying the bundled vehicle, handling an abort


@pytest.mark.parametrize("example", [e for e in EXAMPLES if not e.flies], ids=lambda e: e.name)
def test_an_example_runs(example: Example, tmp_path: Path) -> None:
    run(example, tmp_path)
