"""The results documentation generated from the record types: JSON Schemas and field tables.

``python -m tests.helpers.results_docs`` (``make schema``) rewrites ``docs/schema/*.schema.json``
and the generated blocks of ``docs/RESULTS.md``; ``tests/tools/common/test_results_schema.py``
fails when the committed files differ from what the records give.
"""

from __future__ import annotations

from pathlib import Path

from tools.bench.records import BenchResults
from tools.common.records import Record, load
from tools.common.records_schema import reference_markdown, replace_block, schema_text
from tools.jitter.records import JitterResults
from tools.study.records import StudyResults

ROOT = Path(__file__).resolve().parents[2]
RESULTS_MD = ROOT / "docs" / "RESULTS.md"

DOCUMENTS: tuple[tuple[str, type[Record], str], ...] = (
    ("study", StudyResults, "brake-study results.json"),
    ("jitter", JitterResults, "brake-jitter results.json"),
    ("bench", BenchResults, "brake-bench benchmarks.json"),
)
"""(name, document record, title): ``docs/schema/<name>.schema.json`` and the ``<name>``
block of ``docs/RESULTS.md``."""


def schema_path(name: str) -> Path:
    """The committed JSON Schema of document ``name``."""
    return ROOT / "docs" / "schema" / f"{name}.schema.json"


def results_md(text: str) -> str:
    """``text`` (docs/RESULTS.md) with every generated block as the records give it."""
    for name, record, _ in DOCUMENTS:
        text = replace_block(text, name, reference_markdown(record))
    return text


def regenerate() -> list[Path]:
    """Write every schema and the generated blocks of RESULTS.md; returns the files written."""
    written = []
    for name, record, title in DOCUMENTS:
        path = schema_path(name)
        path.write_text(schema_text(record, title), encoding="utf-8")
        written.append(path)
    RESULTS_MD.write_text(results_md(RESULTS_MD.read_text(encoding="utf-8")), encoding="utf-8")
    return [*written, RESULTS_MD]


def check_output(name: str, path: Path) -> Record:
    """Check a tool's real output file ``path`` (document ``name``): it validates against the
    committed JSON Schema, loads as its record, and that record writes the file's text again,
    byte for byte. Returns the record."""
    import json

    import jsonschema

    text = path.read_text(encoding="utf-8")
    schema = json.loads(schema_path(name).read_text(encoding="utf-8"))
    jsonschema.Draft202012Validator(schema).validate(json.loads(text))
    record = next(r for n, r, _ in DOCUMENTS if n == name)
    loaded = load(record, path)
    assert json.dumps(loaded.to_json(), indent=1) + "\n" == text
    return loaded


if __name__ == "__main__":
    for written in regenerate():
        print(f"wrote {written.relative_to(ROOT)}")
