"""The README says what the code does: its Config table, quick start and module map are checked here."""

import dataclasses
import re
from pathlib import Path

from dove_ref.config import Config, field_docs

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def test_the_config_table_lists_every_field_with_its_default_and_docstring():
    docs = field_docs()
    for field in dataclasses.fields(Config):
        row = f"| `{field.name}` | `{getattr(Config(), field.name)}` | {docs[field.name]} |"
        assert row in README, f"README's Config table is stale for {field.name}: regenerate it"


def test_the_quick_start_is_the_two_documented_commands():
    block = re.search(r"## Quick start\s+```bash\n(.*?)```", README, re.S).group(1).strip().splitlines()
    assert block == ['pip install -e . && python examples/sparse_pendulum.py', 'pip install -e ".[test]" && pytest']


def test_every_module_in_the_map_exists():
    root = Path(__file__).resolve().parents[1]
    for name in re.findall(r"`(dove_ref/\w+\.py)`", README):
        assert (root / name).exists(), name
